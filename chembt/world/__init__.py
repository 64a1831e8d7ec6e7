"""The lab a run happens in: layouts (chembt.world.layout) and binding experiments to them."""
