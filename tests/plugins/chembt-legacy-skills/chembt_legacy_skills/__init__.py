"""A plugin as written against chembt's first documented skill API; it must keep working (issue 18, item 11)."""
