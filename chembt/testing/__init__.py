"""The test kit for skill authors: run a skill on a lab, on the run's clock, and look at what it did.

With pytest the fixtures come from the plugin (registered under ``pytest11``, so they are
available in any project that has chembt installed)::

    def test_my_skill(skill_runner):
        run = skill_runner("stir", {"speed": "300 rpm", "duration": "10 s"})
        assert run.status == "SUCCESS"
        assert any(e["kind"] == "reading" for e in run.events)

Fixtures: ``chembt_lab`` (the paper lab, or ``@pytest.mark.chembt_lab("labs/x.yaml")``),
``sim_backend`` (the pybullet world of that lab with its clock, seed from
``@pytest.mark.chembt_seed(N)``, default 0), ``skill_context``, ``skill_runner``
(runs one skill through the real executive into a record under tmp_path),
``fake_backend`` (an in-memory backend for tree-logic tests; see chembt.testing.fakes).
"""

from chembt.testing.runner import SkillRun, run_skill

__all__ = ["SkillRun", "run_skill"]
