name: opendrive_geometry
description: "OpenDRIVE road with every plan-view kind (line, arc, spiral, poly3, paramPoly3), 10 m/s"
notes: >
  Not a thesis test: scenarios/data/opendrive_geometry.xodr (written by
  tools/make_opendrive_examples.py) uses each plan-view geometry of ASAM OpenDRIVE once or
  more: line, spiral, arc, poly3, paramPoly3 with pRange arcLength and normalized; a laneOffset
  of 0.25 m, a shoulder that widens from 1 to 2 m, a 3 % grade and an arc superelevated
  0.04 rad. Its objects, signal, road marks and controller are not read (the run says so once).
  Path: the centre of lane -1. Default tunings and a speed profile limited by friction and comfort.
path:
  spacing_m: 0.01
  opendrive: {file: data/opendrive_geometry.xodr, road: 7}
speed_mps: 10.0
speed_profile: {kind: limit}
duration_s: 60.0
