"""Long XDL files made to measure: the parser's benchmark (tools/bench_xdl.py) and its test.

:func:`long_experiment` writes a procedure of ``steps`` top-level steps cycling through the
kinds of step real files hold (additions, stirring, heating, transfers, washes, a
Repeat ended by a Monitor, parameters used by id), so that the time measured is that of
a realistic file, only longer.
"""

from __future__ import annotations

_HEAD = """<?xdl version="2.0.0" ?>
<Synthesis>
  <Metadata description="a long procedure, for measuring" />
  <Hardware>
    <Component id="dish" type="petri_dish" />
    <Component id="water_beaker" type="beaker" />
    <Component id="filter" type="filter" />
  </Hardware>
  <Reagents>
    <Reagent name="water" density="0.998 g/mL" role="solvent" />
    <Reagent name="sodium chloride" solid="true" molecular_weight="58.44 g/mol" />
  </Reagents>
  <Parameters>
    <Parameter id="stir_time" type="time" value="30 s" />
  </Parameters>
  <Procedure>
"""
_TAIL = """  </Procedure>
</Synthesis>
"""
_CYCLE = (
    '<Add vessel="dish" reagent="water" volume="{ml} mL" stir="true" stir_speed="300 rpm" />',
    '<Stir vessel="dish" time="stir_time" stir_speed="300 RPM" />',
    '<AddSolid vessel="dish" reagent="sodium chloride" amount="{mmol} mmol" />',
    '<HeatChillToTemp vessel="dish" temp="{temp} °C" stir="true" />',
    '<Transfer from_vessel="water_beaker" to_vessel="dish" volume="{ml} mL" />',
    '<Wait time="{s} s" comment="" />',
    (
        '<Repeat>\n      <Stir vessel="dish" time="60 s" />\n'
        '      <Monitor vessel="dish" quantity="turbidity" threshold="2 %" max_repeats="5" />\n    </Repeat>'
    ),
    '<WashSolid vessel="filter" solvent="water" volume="{ml} mL" repeat="2" stir="solvent" />',
    '<StopHeatChill vessel="dish" />',
    '<Dissolve vessel="dish" solvent="water" volume="{ml} mL" temp="40 °C" time="1 min" />',
)


def long_experiment(steps: int = 1000) -> str:
    """The text of an XDL file with ``steps`` top-level steps (line of step i: :func:`step_line`)."""
    body = []
    for i in range(steps):
        template = _CYCLE[i % len(_CYCLE)]
        body.append("    " + template.format(ml=1 + i % 5, mmol=1 + i % 3, temp=30 + i % 20, s=5 + i % 7))
    return _HEAD + "\n".join(body) + "\n" + _TAIL


def step_line(text: str, index: int) -> int:
    """The line where top-level step ``index`` (from 0) of :func:`long_experiment`'s text starts."""
    head = _HEAD.count("\n")
    return head + 1 + sum(_CYCLE[i % len(_CYCLE)].count("\n") + 1 for i in range(index))
