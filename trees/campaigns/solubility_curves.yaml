# Solubility curves of potassium nitrate and potassium alum from 25 to 70 °C: one dish per temperature, three
# seeds each; the campaign fits van 't Hoff (ln x against 1/T) per solute and plots the points against the
# literature. Each point's solute is what about 35 g of water dissolves at the temperature the dish settles at
# (30 g for alum at 70 °C, to fit the dish; the plate's proportional control holds it about 5 % of the way from
# the room below the setpoint) and its first water 80 % of that (see trees/solubility_curve_alum.xdl).
#   chembt campaign trees/campaigns/solubility_curves.yaml --workers 2
name: solubility_curves
runs:
  experiments:
    - path: trees/solubility_curve_kno3.xdl
      parameters:
        - {temperature: 25 °C, solute_mass: 13.3 g, water: 28 mL}
        - {temperature: 40 °C, solute_mass: 21.7 g, water: 28 mL}
        - {temperature: 55 °C, solute_mass: 32.6 g, water: 28 mL}
        - {temperature: 70 °C, solute_mass: 45.3 g, water: 28 mL}
    - path: trees/solubility_curve_alum.xdl
      parameters:
        - {temperature: 25 °C, solute_mass: 5.0 g, water: 28 mL}
        - {temperature: 40 °C, solute_mass: 9.5 g, water: 28 mL}
        - {temperature: 55 °C, solute_mass: 20.1 g, water: 28 mL}
        - {temperature: 70 °C, solute_mass: 39.5 g, water: 24 mL}
  labs: [trees/campaigns/curves_lab.yaml]
  robots: [panda8]
  seeds: [0, 1, 2]
timeout: 45 min
