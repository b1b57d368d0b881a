"""The scenario file's keys, each with its unit or meaning: the schema the parsers of :mod:`.schema`
check against, printed by ``rbfcontrol scenarios --keys`` and generated into ``docs/scenario-file.md``
(:mod:`.reference`; a test keeps the two in step)."""

from __future__ import annotations

#: the keys outside any table: {key: description}
TOP_LEVEL: dict[str, str] = {
    "extends": "a built-in scenario name or a scenario file (relative to this one) whose keys this file changes",
    "name": "the scenario's name in the outputs and in the default results folder (default: the file's name)",
}

#: table: {key: description with its unit}
SCHEMA: dict[str, dict[str, str]] = {
    "robot": {"preset": "built-in arm name (a DH table shipped with the package)",
              "dh": "DH table file (relative to the scenario file)",
              "urdf": "URDF file (relative to the scenario file); its package:// meshes resolve against its folder",
              "example_robot_data": "a robot name example-robot-data's loader knows (e.g. 'ur5', 'panda')",
              "ee_frame": "end-effector frame of a URDF (default: the last frame of the chain of revolute joints "
                          "from the base, named by the run)",
              "locked_joints": "[rad or m] { joint = value }: joints held fixed (grippers, joints outside the arm; "
                               "default: those off the chain to ee_frame, at their neutral value)",
              "ik_seed_deg": "[deg] IK seed of the start configuration (default: searched, by the whole path)",
              "max_condition": "[-] bound on cond(J) (default 1e3)"},
    "trajectory": {"kind": "'spiral' (eq. 24) or 'multisine' (an exciting Fourier series per axis)",
                   "center": "[m] centre (3)", "radius": "[m] of the spiral",
                   "omega": "[rad/s] the spiral's angular rate, or the multisine's base frequency ω₀",
                   "z_rate": "[m/s] the spiral's rise", "z_amplitude": "[m] the spiral's z oscillation instead",
                   "z_omega": "[rad/s] of the z oscillation",
                   "harmonics": "[-] multisine: the harmonics h_k of ω₀ (whole numbers)",
                   "amplitudes": "[m] multisine: 3 rows (x, y, z) of one amplitude per harmonic",
                   "phases": "[rad] multisine: 3 rows of one phase per harmonic (default 0)"},
    "environment": {"kind": "'wall' (eq. 25) or 'none'", "position": "[m] along the normal",
                    "normal": "[-] into the wall", "stiffness": "[N/m] K_e",
                    "damping": "[N s/m] B_e: the wall's reaction K_e δ + B_e δ̇, never pulling (default 0, the paper's)",
                    "contact": "spring (eq. 25 at the tip, default) | mujoco (MuJoCo's soft contact: plant.engine = "
                               "'mujoco', docs/plants.md)",
                    "friction": "[-] μ of the wall (contact = 'mujoco'; default 0, the paper's frictionless wall)"},
    "impedance": {"mass": "[kg] M_m", "damping": "[N s/m] B_m", "stiffness": "[N/m] K_m"},
    "controller": {"kind": "rbf | pd | exact (the plant's own model) | nominal (the controllers' model) | "
                           "parametric (Slotine-Li on the inertial parameters, control/parametric.py) | "
                           "python (a class of one's own: class)",
                   "class": "module:Class of kind = 'python', the module beside the scenario file or on sys.path "
                            "(docs/user-controller.md)",
                   "lambda": "[1/s] Λ", "k": "[N s/m] K", "k_s": "[N] robust gain",
                   "boundary_layer": "[m/s] φ of sat(r/φ); 0 = sgn(r)", "gamma": "[kg s²/m²] Γ of D̂_x",
                   "m": "[kg/m²] M of Ĉ_x", "n": "[N/m] N of Ĝ_x", "sigma": "[1/s] σ-modification leakage",
                   "projection": "[-] bound on each network's weight norm; 0 = off",
                   "dead_zone": "[m/s] no adaptation while |r| is below it; 0 = off",
                   "law": "tracking (eq. 23) | composite | rls: eq. 23 plus a prediction-error term (control/laws.py)",
                   "composite": "[1/s] γ_p of the composite law's normalised prediction-error gradient",
                   "rls_gain": "[-] ρ in [0, 1]: share of the recursive least-squares correction applied",
                   "forgetting": "[-] λ in (0, 1] of the rls law, per update (1: no forgetting)",
                   "rls_every": "[-] control periods between two rls updates (default 10)",
                   "initial_covariance": "[-] P(0) = p₀ I of the rls law (default 10)",
                   "max_covariance": "[-] bound on the mean diagonal of the rls covariance (default 1e4)",
                   "gamma_theta": "[-] Γ_θ of the parametric controller's θ̂ law, one scalar (default 10; 0 holds θ̂)",
                   "theta_initial": "model | zero | file: the parametric controller's θ̂(0) (default: the controllers' "
                                    "model)",
                   "theta_file": "model file (model.npz of a parametric run) for theta_initial = 'file', relative to "
                                 "the scenario file",
                   "theta_friction": "true | false: the parametric controller's viscous and Coulomb columns per joint",
                   "theta_friction_velocity": "[rad/s] v of their Coulomb column tanh(q̇ / v) (default 0.01)",
                   "theta_projection": "true | false: θ̂ back onto the physically consistent set after each update "
                                       "(default false: docs/parametric.md)",
                   "theta_base": "true | false: θ̂ holds the base parameters (a pivoted QR of the regressor), not 10 "
                                 "per body (default false)",
                   "rbf": "table of network options"},
    "controller.rbf": {"centres": "line | grid | path | path_grid | kmeans (k-means of the planned joint path's "
                                  "samples, seeded) | given",
                       "nodes": "[-] nodes (per input for grid and path_grid)",
                       "c_form": "z (eq. 11: Ĉ_x on [q; q̇]) | linear_dq (Ĉ_x = Σ_i q̇_i C_i(q), on a layer on q)",
                       "c_nodes": "[-] nodes of the linear_dq form's layer on q (per joint for path_grid)",
                       "box_margin": "[rad, rad/s] path_grid: margin around the planned path's box (default 0.1)",
                       "q_box": "[rad] [low, high] of every joint (line, grid)",
                       "dq_box": "[rad/s] [low, high] of every joint rate (line, grid)",
                       "width_rule": "fixed | spacing", "width": "[rad or rad/s] b for 'fixed'",
                       "width_factor": "[-] b = factor × centre spacing for 'spacing'",
                       "centres_q": "[rad] (l, n) given centres on q",
                       "centres_z": "[rad, rad/s] (l, 2n) given centres on z",
                       "initial": "zero | fit | file: initial weights: zero, a least-squares fit to Pinocchio's "
                                  "matrices in a tube around the path (rbfcontrol.control.fitting), or a learned "
                                  "model file (its layers too)",
                       "weights": "learned model file (model.npz of an rbf run) for initial = 'file', relative to "
                                  "the scenario file",
                       "fit_samples": "[-] states sampled for initial = 'fit' (default 2000)"},
    "simulation": {"duration": "[s] simulated time", "dt": "[s] control period", "integrator": "rk4 | euler",
                   "substeps": "[-] plant steps per control period, or 'auto' (default: enough for the wall)",
                   "start": "equilibrium | reference", "seed": "[-] random seed (noise)"},
    "sensor": {"noise_std": "[N] standard deviation of white noise on each axis of the measured F_e",
               "dropout": "[s] [start, end] window in which the force sensor fails",
               "dropout_mode": "zero | hold: what the failed sensor reads (0 N, or its last value)"},
    "posture": {"rest_deg": "[deg] rest posture of a redundant arm's null-space task (default: the start)",
                "stiffness": "[1/s²] k_p of τ₀ = D (k_p (q_rest − q) − k_d q̇) + G, applied through Nᵀ (n > 3 only)",
                "damping": "[1/s] k_d of the posture task",
                "gravity_compensation": "true | false: G(q) in τ₀ (default true; the null space sags without)"},
    "payload": {"mass": "[kg] point mass added at the tip, unknown to the rbf, pd and nominal controllers (exact, "
                        "the oracle, sees it)",
                "time": "[s] when it is added", "offset": "[m] its position in the ee frame"},
    "plant": {"mass_scale": "[-] each link's mass and rotational inertia times this, the centre of mass unchanged "
                            "(one value, or one per link)",
              "com_offset": "[m] each link's centre of mass moved by [x, y, z] in the link's frame (one, or one per "
                            "link)",
              "armature": "[kg m²] each joint's rotor inertia (one value, or one per joint)",
              "friction_model": "coulomb_viscous | sigmoid (Gaz et al. 2019): the joints' friction (sim/friction.py)",
              "friction_viscous": "[N m s/rad] b of b q̇, in either model (one value, or one per joint)",
              "friction_coulomb": "[N m] f_c of coulomb_viscous's f_c tanh(q̇ / friction_velocity) (one, or per joint)",
              "friction_velocity": "[rad/s] the tanh's smoothing velocity (default 0.01; one, or per joint)",
              "friction_phi1": "[N m] φ1 of the sigmoid φ1/(1 + e^(−φ2 (q̇ + φ3))) − φ1/(1 + e^(−φ2 φ3))",
              "friction_phi2": "[s/rad] φ2 of the sigmoid (one value, or one per joint)",
              "friction_phi3": "[rad/s] φ3 of the sigmoid (one value, or one per joint)",
              "torque_limit": "[N m] each joint's torque saturates at ±this (one, or one per joint; default: none)",
              "torque_rate_limit": "[N m/s] the applied torque moves at most this fast (one, or per joint)",
              "velocity_limit": "[rad/s] a joint rate past this stops the run, as a reflex (one, or per joint)",
              "delay": "[periods] between a measurement and the torque computed from it reaching the plant",
              "engine": "pinocchio | mujoco: the plant's dynamics (mujoco: the optional extra, docs/plants.md)"},
    "encoder": {"noise_std": "[rad] white noise on each measured joint angle (one value, or one per joint)",
                "resolution": "[rad] each measured angle quantized to a multiple of this (one, or per joint)",
                "velocity": "plant | difference: the measured rates, the plant's or the filtered difference of q",
                "velocity_cutoff": "[Hz] the difference's first-order filter (default 100, below 1/(2 dt))",
                "seed": "[-] the noise's random seed (default: simulation.seed)"},
}
