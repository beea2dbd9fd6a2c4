# KTH Research Concept Vehicle (RCV) parameters: the one source of numbers for the MPC's
# prediction models, the bicycle plant and the MuJoCo model.
#
# Values marked "Table 3.1" are the thesis's (Belven 2015). Every other value is an
# assumption, stated with its reason. SI units, angles in radians.
#
# Mass: Table 3.1 says m = 600 kg already includes two passengers and everything else; the
# printed eq 4.2 nevertheless divides by m + mj = 625 kg. rcvsim's MPC and MuJoCo model use
# mass_kg = 600 (they must agree); only the bicycle plant, which reproduces the printed
# equations, uses mass_kg + unsprung_mass_kg = 625 kg.
vehicle:
  mass_kg: 600.0                        # Table 3.1: total mass including two passengers
  unsprung_mass_kg: 25.0                # Table 3.1: mj; taken as per corner (MuJoCo), and added once in eq 4.2
  yaw_inertia_kgm2: 1181.0              # Table 3.1: Jz about the CoG
  cornering_stiffness_front_npr: 50000.0  # Table 3.1: Cf, per axle
  cornering_stiffness_rear_npr: 50000.0   # Table 3.1: Cr, per axle
  lf_m: 1.1                             # Table 3.1: CoG to front axle
  lr_m: 0.9                             # Table 3.1: CoG to rear axle
  rolling_resistance_coeff: 0.0175      # Table 3.1: fr
  frontal_area_m2: 2.25                 # Table 3.1: Af
  drag_coefficient: 1.3                 # Table 3.1: Cd
  steer_max_rad: 0.24                   # Table 3.1: |delta_f|, |delta_r|
  steer_rate_max_radps: 0.8             # Table 3.1: |d delta / dt|
  air_density_kgpm3: 1.225              # assumption: ISA sea level, 15 degC
  gravity_mps2: 9.81                    # assumption: standard value used in the thesis era
  track_width_m: 1.5                    # assumption: RCV is ~1.6 m wide; wheel centres 1.5 m apart
  cog_height_m: 0.45                    # assumption: low floor-mounted battery packs, two seated occupants
  wheel_radius_m: 0.3                   # assumption: 15-inch rim with a low-profile tyre
  width_m: 1.7                          # assumption: outside of the tyres, track_width_m + one tyre width (mujoco.wheel_width_m); used for the lane check

# MuJoCo model of the RCV (rcvsim/plants/mujoco). The thesis gives none of these; each value is
# an assumption with its reason. Mass, CoG, Jz, lf/lr, track, CoG height and wheel radius come
# from `vehicle:` above (one source of numbers); the chassis inertial is solved so that chassis +
# four corners have the total mass, CoG and yaw inertia of Table 3.1.
mujoco:
  timestep_s: 0.005                     # 200 Hz physics: 6 sub-steps per 0.03 s control step, 10 per 0.05 s; the fastest explicit mode (wheel spin vs tyre spring, ~140 rad/s) has omega dt ~0.7 < 2
  chassis_roll_inertia_kgm2: 250.0      # sprung body about its CoM; radius of gyration ~0.7 m over 500 kg (occupants near the axis)
  chassis_pitch_inertia_kgm2: 900.0     # sprung body about its CoM; ~0.8 of Jz, usual for a short car
  chassis_length_m: 2.6                 # visual/collision box of the body shell (RCV is ~2.6 m long)
  chassis_height_m: 0.6                 # body box height; its underside clears the road by ~0.2 m at ride height
  knuckle_mass_kg: 10.0                 # upright + steering knuckle + in-wheel motor stator; with wheel_mass_kg sums to vehicle.unsprung_mass_kg
  wheel_mass_kg: 15.0                   # rim + tyre + motor rotor (spins)
  wheel_spin_inertia_kgm2: 0.6          # rim + tyre + rotor about the axle (15-inch wheel ~0.5-0.8)
  wheel_width_m: 0.2                    # visual tyre width (low-profile 195-205 tyre)
  suspension_frequency_hz: 1.8          # sprung ride frequency per corner; springs sized per axle so the static sag is equal front/rear
  suspension_damping_ratio: 0.35        # of critical, per corner; a usual comfort/handling compromise
  anti_roll_front_npm: 0.0              # no front bar
  anti_roll_rear_npm: 30000.0           # rear bar, N per m of left-right travel difference (roll stiffness k t^2 = 68 kN m/rad; with the springs 85 % of the car's 103 kN m/rad is at the rear): the lightly loaded front axle (45 %) would otherwise saturate first and cap the steady lateral acceleration at ~0.9 mu g
  suspension_travel_m: 0.1              # bump/rebound stop, each way from ride height (>= static sag so the droop stop holds a lifted wheel)
  steer_servo_time_constant_s: 0.03     # first-order lag of each corner servo (tau = kv/kp): ~5 Hz bandwidth, usual for a steer-by-wire corner actuator. The MPC does not model it; sturn dynamic-4ws max deviation is 0.03/0.11/0.14/0.31 m at tau 0.01/0.02/0.03/0.05 s
  steer_servo_damping_nmsprad: 400.0    # kv of the steering position servo; kp = kv/tau. Large vs the steer inertia (~0.4 kg m^2) so the lag is first order
  steer_joint_limit_rad: 0.26           # mechanical stop just beyond vehicle.steer_max_rad; the command is clipped at steer_max_rad
  motor_torque_max_nm: 300.0            # per in-wheel motor, drive and regenerative braking; 4 x 300 / 0.3 m / 600 kg = 6.7 m/s^2, above the MPC's 2.45
  contact_timeconst_s: 0.02             # MuJoCo solref time constant of the tyre spheres' contacts in the standalone scene.xml (>= 2 timesteps); the plant uses tyre.vertical_* instead
  contact_dampratio: 1.0                # MuJoCo solref damping ratio of those contacts
  settle_time_s: 0.6                    # reset: car held in x/y/yaw while the suspension settles (~2.5 suspension decay times)
  wheel_lift_timeout_s: 0.5             # a wheel without contact for longer ends the run (off_road)
  rollover_angle_rad: 1.05              # |roll| or |pitch| beyond ~60 deg ends the run (off_road)
  tyre:
    shape_factor: 1.3                   # Magic Formula C (lateral, passenger car ~1.3); B is set so the peak is at normalised slip 1
    longitudinal_stiffness_per_load: 25.0   # C_kappa / Fz, per unit slip ratio (passenger tyres 20-30); peak slip ratio ~0.12 at mu 0.9
    cornering_load_sensitivity: 4.0     # C_alpha(Fz) ~ sin(2 atan(Fz / (c2 Fz0))): c2 = 4 puts the stiffness maximum at 4x the static load (1.43x stiffness at 1.55x load)
    friction_load_sensitivity: -0.05    # mu(Fz) = mu (1 + p (Fz - Fz0)/Fz0), like Pacejka's pDy2; mild: ~1.5 % of grip lost to load transfer at 0.9 g
    lateral_relaxation_length_m: 0.4    # sigma_alpha, ~ tyre radius for passenger tyres
    longitudinal_relaxation_length_m: 0.3  # sigma_kappa; long enough that the wheel-spin / tyre-spring mode stays explicit-stable at timestep_s
    low_speed_damping_ratio: 0.5        # damping of the tyre-deflection spring at standstill (fades out by low_speed_mps)
    low_speed_mps: 2.0                  # below this speed the standstill damping blends in linearly
    max_normalised_slip: 3.0            # deflection states are clipped here (sliding), so a sliding tyre at standstill has no wind-up
    rolling_resistance_blend_mps: 0.1   # sign(vx) of the rolling resistance is smoothed over +-this wheel speed
    vertical_stiffness_npm: 250000.0    # radial tyre spring (passenger tyres 200-300 kN/m): ~6 mm static deflection, wheel hop ~16 Hz on the 25 kg corner
    vertical_damping_nspm: 1500.0       # radial tyre damping, ~0.3 of critical for the corner on the tyre spring (the suspension damper adds more)
