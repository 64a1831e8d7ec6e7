# The paper's bench for solubility curves (chembt campaign trees/campaigns/solubility_curves.yaml): paper_lab
# with the sucrose beaker holding potassium nitrate instead, and more alum (a curve's hottest point
# dissolves about 40 g of either in the dish).
# The heated vessel is a 100 mL beaker, not the paper's Petri dish: a chemist's choice to limit evaporation (issues
# 19.4, 22.4). The open dish loses water while hot, and the crystals grow back only as fast as the solution's excess
# over saturation lets them, so the solution stays supersaturated by about E / (W k) (E the evaporation, W the water,
# k the crystals' growth) and the last crystals vanish with too little water: in the dish the 70 °C points came out
# 2.5-5.4 % high against the simulator's truth. By chembt.sim.thermal.evaporation_g_per_s at 70 °C (room 21 °C, 45 %
# humidity, 0.05 m/s draught, 300 rpm, the open surface the vessel's inner radius) the dish loses 47 g/h, a 250 mL
# beaker (70 mm across) 30 g/h, this 100 mL beaker (52 mm) 17 g/h. Its 24.5 mm opening catches the solid's pour since
# the pour aims a powder's stream (chembt/tamp/samplers/pour.py landing_offsets: 38 g of KNO3 or alum, seeds 0-4,
# nothing spilled; before, all of it missed); 38 g of solid and the 30 g of water a point needs fill it about half.
# The paper's bench (Yoshikawa et al., "Chemistry Lab Automation via Constrained Task and
# Motion Planning"): a Franka Panda with the 8th joint at the wrist, an IKA RET
# control-visc hotplate-stirrer with its built-in scale and a Petri dish (here the beaker) with a stir bar on
# it, a Sartorius precision balance with the water beaker on it, and beakers of solid.
# World frame: robot base at the origin, x away from the robot, z up, table top at z = 0.
name: curves_lab
description: Panda arm, IKA hotplate-stirrer-scale with a 100 mL beaker, Sartorius balance, beakers of water and solids.

table:
  size: [1.4 m, 1.4 m]
  center: [0.35, 0.0]
  thickness: 40 mm

robot:
  model: panda8
  base: {xyz: [0, 0, 0], yaw: 0 deg}

# Intel RealSense D435i colour stream (640x480, about 42.5 degrees vertical field of view),
# mounted on the gripper beside the fingers, looking along the approach direction.
camera:
  link: tcp
  width: 640
  height: 480
  fov_y: 42.5 deg
  mount: {xyz: [0.065, 0.0, -0.09], rpy: [0, 0, 0]}
  near: 30 mm
  far: 3 m

devices:
  - id: hotplate
    model: ika_ret_control_visc
    port: sim
    serial: {baudrate: 9600, bytesize: 7, parity: E, stopbits: 1}
    pose: {xy: [0.52, -0.28], yaw: 0 deg}
    size: [270 mm, 160 mm, 105 mm]
    max_temperature: 340 °C
  - id: balance
    model: sartorius_entris
    port: sim
    serial: {baudrate: 9600, bytesize: 8, parity: N, stopbits: 1}
    pose: {xy: [0.50, 0.30], yaw: 0 deg}
    size: [300 mm, 220 mm, 80 mm]

vessels:
  - id: dish  # the experiments' name for the heated vessel: a 100 mL beaker with a stir bar (see the top)
    kind: beaker
    radius: 26 mm
    height: 70 mm
    wall: 1.5 mm
    capacity: 100 mL
    max_carry: 0 mL
    tag: {id: 0, size: 25 mm}
    stands_on: hotplate
    stir_bar: true
    max_temperature: 120 °C
  - id: water_beaker
    kind: beaker
    radius: 35 mm
    height: 95 mm
    wall: 2 mm
    capacity: 250 mL
    max_carry: 200 mL
    tag: {id: 1, size: 30 mm}
    stands_on: balance
    contents: {water: 150 mL}
  - id: nacl_beaker
    kind: beaker
    radius: 26 mm
    height: 70 mm
    capacity: 100 mL
    max_carry: 100 mL
    tag: {id: 2, size: 25 mm}
    pose: {xy: [0.62, -0.02]}
    contents: {nacl: 60 g}
  - id: kno3_beaker
    kind: beaker
    radius: 26 mm
    height: 70 mm
    capacity: 100 mL
    max_carry: 100 mL
    tag: {id: 3, size: 25 mm}
    pose: {xy: [0.62, 0.10]}
    contents: {kno3: 70 g}
  - id: alum_beaker
    kind: beaker
    radius: 26 mm
    height: 70 mm
    capacity: 100 mL
    max_carry: 100 mL
    tag: {id: 4, size: 25 mm}
    pose: {xy: [0.30, -0.45]}
    contents: {alum: 70 g}

# Where each XDL reagent's stock is (XDL reagent name -> vessel id).
reagents:
  water: water_beaker
  sodium chloride: nacl_beaker
  NaCl: nacl_beaker
  potassium nitrate: kno3_beaker
  KNO3: kno3_beaker
  potassium alum: alum_beaker
  alum: alum_beaker
