# The paper's bench for solubility curves (chembt campaign trees/campaigns/solubility_curves.yaml): paper_lab
# with the sucrose beaker holding potassium nitrate instead, and more alum (a curve's hottest point
# dissolves about 40 g of either in the dish).
# The paper's bench (Yoshikawa et al., "Chemistry Lab Automation via Constrained Task and
# Motion Planning"): a Franka Panda with the 8th joint at the wrist, an IKA RET
# control-visc hotplate-stirrer with its built-in scale and a Petri dish with a stir bar on
# it, a Sartorius precision balance with the water beaker on it, and beakers of solid.
# World frame: robot base at the origin, x away from the robot, z up, table top at z = 0.
name: curves_lab
description: Panda arm, IKA hotplate-stirrer-scale with a Petri dish, Sartorius balance, beakers of water and solids.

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
  - id: dish
    kind: petri_dish
    radius: 45 mm
    height: 16 mm
    wall: 1.5 mm
    capacity: 70 mL
    max_carry: 0 mL
    tag: {id: 0, size: 30 mm}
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
