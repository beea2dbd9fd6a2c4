name: opendrive_hill
description: "OpenDRIVE road: a crest (+-6 %) and a left curve superelevated 0.06 rad, right lane, 10 m/s"
notes: >
  Not a thesis test: a road read from an ASAM OpenDRIVE file (scenarios/data/opendrive_hill.xodr,
  written by tools/make_opendrive_examples.py). The path is the centre of the first right-hand
  driving lane (lane -1, 1.75 m right of the reference line); the grade comes from the file's
  elevation profile (parabolic vertical curves 0 -> +6 % -> -6 % -> 0) and the bank from its
  superelevation (0.06 rad toward the centre of the R 60 m curve, ramped over the spirals). The
  MuJoCo car drives the 3D road meshed from them; the bicycle plant feels the same grade and bank.
  Default tunings (assets/rcv/tuning.yaml) and a speed profile limited by friction and comfort.
path:
  spacing_m: 0.01
  opendrive: {file: data/opendrive_hill.xodr, road: 1}
speed_mps: 10.0
speed_profile: {kind: limit}
duration_s: 60.0
