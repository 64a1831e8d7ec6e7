"""A small third-party chembt skill plugin (the shape a lab's own skills package takes)."""
