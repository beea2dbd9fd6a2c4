name: rcv_track_15kph
description: "Thesis §4.7 real-vehicle test at 15 kph: K2WS, Ts 0.05 s, Hp 5, Hc 4, 2.2 % banked track, start 3 m off the path"
notes: >
  The thesis's recorded path is not published; scenarios/data/rcv_track.csv is a synthetic
  recording resembling Figure 4.82 (see scenarios/data/README.md), read as latitude/longitude
  with eq 4.12-4.15 and headings averaged over 13 samples (six behind to six ahead, §4.7.2).
  The 2.2 % bank of the DRIVELAB maneuver court is modelled as a plane falling 2.2 % toward +Y.
  The references take their differences between neighbouring path points
  (reference_differences: path), so the averaged headings are the ones tracked, as in §4.7.2
  where all references were generated offline from the recorded points.
  The real car measured its state with the sensors of Table 4.1, so their noise is on.
path:
  spacing_m: 0.05
  csv: {file: data/rcv_track.csv, columns: latlon, conditioning: thesis, heading_window: 13}
surface: {type: inclined_plane, grade: 0.022, downhill_heading_rad: 1.5707963267948966}
start: {lateral_offset_m: 3.0}
noise: {enabled: true}
seed: 4
speed_mps: 4.167
duration_s: 120.0
mpc: {ts_s: 0.05, hp: 5, hc: 4, reference_differences: path, reference_step: thesis}
controllers:
  kinematic-2ws: {q: [1, 1, 5, 5], r: [1, 1], steer_rate_max_radps: 0.48}
