"""The behaviour-tree executive: skill plugins, the plan-to-tree compiler, the tick loop.

``chembt.bt.skill`` is the plugin contract (Skill, SkillManifest, Param, SkillContext);
``registry`` discovers skills through the ``chembt.skills`` entry points; ``compiler``
turns a Plan into a py_trees tree; ``executive`` ticks it on a Clock and halts safely.
"""
