"""Pipeline section: the orchestration choices of :class:`nova.pipeline.Pipeline` (association gates, acquisition,
the hold behaviour, obstacle-point filters and memory, box completion) and the drone's world-velocity filter
(:class:`nova.estimation.world_velocity.WorldVelocityFilter`). The issues leave these open; each description says
why its default is what it is (measurements in docs/simulation.md and docs/estimation.md)."""

from __future__ import annotations

from typing import Optional

from pydantic import Field, model_validator

from nova.config.base import Section, vector


class WorldVelocityConfig(Section):
    """The drone's velocity over the ground from the IMU and depth odometry (docs/estimation.md)."""

    accel_noise: float = Field(
        0.15, gt=0, le=10,
        description="Velocity random walk (m/s²/√s): IMU noise, attitude error × g.")
    bias_walk: float = Field(
        0.01, ge=0, le=1,
        description="Accelerometer-bias random walk (m/s²/√s). The IMU's own (a BMI055/BMI088-class IMU as simulated) "
        "is 0.002: part of the honest-filter settings of docs/estimation.md, 'Vertical measurements and the "
        "ground's slope' (opt-in: with them a 60 km/h pass beside a tree came inside the CBF radius).")
    init_bias_std: float = Field(
        0.2, gt=0, le=10,
        description="Initial accelerometer-bias std per axis (m/s²): an uncalibrated BMI055/BMI088 is off by 20–70 mg; "
        "a calibrated one by ≈ 5 mg (0.05, what the simulator's IMU draws; with the honest vertical updates in "
        "docs/estimation.md, 'Vertical measurements and the ground's slope').")
    min_direction_information: float = Field(
        1e5, ge=0, le=1e12,
        description="Odometry eigen-directions with less information than this (1/m², before the inflation) are not"
        " used: σ of Δp there ≳ 3 mm per pair, and the few samples behind them are the least "
        "trustworthy.")
    target_vertical_std_mps: Optional[float] = Field(
        0.5, gt=0, le=10,
        description="Std of the \"target on the ground\" pseudo-measurement v_W,z = v_T,z (m/s); None disables it.")
    init_velocity_std: float = Field(
        0.5, gt=0, le=100,
        description="Initial std (m/s); the filter starts at rest (the vehicle is disarmed on the ground before "
        "acquisition).")
    odometry_inflation: float = Field(
        25.0, ge=1, le=1e6,
        description="The odometry information is divided by this: neighbouring depth pixels' errors are correlated "
        "(stereo matching windows, the simulator's upsampled ray casts), so Λ = Σ w n nᵀ/σ² over-counts"
        " them.")
    odometry_floor_mps: float = Field(
        0.05, gt=0, le=10,
        description="Per-axis std floor of an odometry velocity (m/s), added to the covariance of the observed "
        "directions.")
    odometry_stamp_std_s: float = Field(
        0.0012, ge=0, le=0.1,
        description="Std of a camera frame's timestamp error (s): a pair's mean velocity Δp/dt is off by its "
        "relative dt error, ≈ 2 % of 15 m/s on an 83 ms pair for the RealSense's ± 2 ms host-clock "
        "mapping (uniform: std 1.2 ms).")
    odometry_probe_m: float = Field(
        0.15, ge=0, le=10,
        description="The depth odometry's guess-independence probe (m; 0: off): a second solve starts this far from "
        "the guess along the two least-informed directions, and a direction whose result keeps more than "
        "odometry_max_guess_retained of that offset follows its guess, not the data: its information is "
        "removed before the filter sees it (docs/estimation.md, 'Depth odometry', the guess-independence probe).")
    odometry_max_guess_retained: float = Field(
        0.25, ge=0, le=1,
        description="See odometry_probe_m: the largest fraction of the probe's offset an observed direction may "
        "keep (a measurement that is a quarter its own guess would count the filter's estimate twice).")
    gate_chi2: float = Field(
        25.0, gt=0, le=1e6,
        description="Innovation gate (χ², up to 3 dof); a rejected pair is skipped.")
    max_rejections: int = Field(
        10, ge=0, le=1000,
        description="After this many consecutive gated pairs the next usable one is applied ungated (recover from a"
        " bad state).")
    max_pair_dt_s: float = Field(
        0.8, gt=0, le=5,
        description="Frame pairs further apart are not used (a dropped frame or a pause); at least the pipeline's "
        "odometry_window_s.")
    history_s: float = Field(
        1.0, gt=0, le=10,
        description="IMU history kept for the delayed updates and the attitude interpolation (s).")
    tilt_bias_std: Optional[float] = Field(
        0.17, gt=0, le=10,
        description="Std of the horizontal acceleration bias in T (m/s², per axis) that an attitude source's roll/"
        "pitch error δ makes, g·δ (0.17 for 1°): a Gauss–Markov state of the filter (on by default since the "
        "untouched-seed campaigns of docs/simulation.md 'Step 2 by default'); None leaves it out"
        " (the body-frame accelerometer bias alone cannot hold it: it turns with the heading).")
    tilt_bias_tau_s: float = Field(
        10.0, gt=0, le=1e4,
        description="Correlation time of that bias (s): a flight controller's tilt error changes as the vehicle "
        "accelerates, over seconds.")
    ground_plane: bool = Field(
        True,
        description="Measure that bias from the ground seen in the stereo depth: a level ground's normal, expressed in"
        " T with the attitude source's tilt error δ, is tilted by δ (nova.pipeline.ground_plane). Needs"
        " tilt_bias_std.")
    horizontal_from_vertical: bool = Field(
        True,
        description="Let a vertical measurement (an odometry direction within 45° of the vertical: the ground seen "
        "from above; the target-on-the-ground pseudo-measurement) correct the horizontal states (v_x, v_y, the "
        "accelerometer bias's body x and y, the tilt bias) through their correlations. False: a Schmidt 'consider' "
        "update leaves them to horizontal measurements. Over open ground the correlations come through the body "
        "tilt, and the vertical's unmodelled errors drove v_W metres per second off while its std stayed ≈ 1.3 m/s "
        "(docs/estimation.md, 'Vertical measurements and the ground's slope'; false is opt-in there).")
    fc_attitude_inputs: bool = Field(
        False,
        description="The ground plane and the depth odometry see the scene with the attitude the filter integrates "
        "the IMU with (the flight controller's, carried to the frame's capture time with the gyro) instead of the "
        "UKF's: the tilt-bias state is that attitude's error, and the UKF's tilt differs from it by ≈ 0.4° rms "
        "under the realistic sensing (docs/estimation.md, 'Vertical measurements and the ground's slope'; opt-in).")
    ground_plane_bias_std: Optional[float] = Field(
        None, gt=0, le=1,
        description="Std of what the ground's own slope adds to a ground-plane measurement (m/s², per axis; 0.03 ≈ "
        "g · 0.18°): a Gauss–Markov state b_g of the filter beside b_t, measured together with it (z = b_t + b_g), "
        "so that a slope that persists over many frames is not averaged away as if each frame's error were new. "
        "Measured on the simulator's terrains over 5–40 s windows: 0.006–0.009 (urban-maze) to 0.02–0.026 "
        "(forest-trail, elevated-tracking); 0.03 sits above them (docs/estimation.md, 'Vertical measurements and "
        "the ground's slope'; opt-in). None leaves it out.")
    ground_plane_bias_tau_s: float = Field(
        20.0, gt=0, le=1e4, description="Correlation time of that slope error (s): the ground changes under the drone.")
    ground_plane_stride_px: int = Field(8, ge=1, le=64, description="Depth pixels sampled every this many (px).")
    ground_plane_gate_m: float = Field(
        0.15, gt=0, le=5,
        description="Inliers of the ground plane lie this close to it (m); the first pass takes 0.5 m around the "
        "ground height the target's box gave.")
    ground_plane_min_points: int = Field(200, ge=10, le=100000, description="Fewer inliers: no measurement.")
    ground_plane_min_extent_m: float = Field(
        1.0, gt=0, le=100,
        description="The inliers' horizontal spread (std along their narrower axis, m) must reach this: a strip "
        "of ground leaves the slope across it unobserved.")
    ground_plane_max_tilt_deg: float = Field(
        3.0, gt=0, le=30,
        description="A fitted plane steeper than this is a slope or a ramp, not a tilt error: no measurement.")
    ground_plane_inflation: float = Field(
        25.0, ge=1, le=1e6,
        description="The slope's least-squares covariance is multiplied by this (neighbouring stereo pixels' errors "
        "are correlated), as odometry_inflation.")
    ground_plane_floor_mps2: float = Field(
        0.02, gt=0, le=10,
        description="Per-axis std floor of a ground-plane bias measurement (m/s²; 0.02 ≈ g · 0.12°): the ground is "
        "level only so far.")

    @model_validator(mode="after")
    def _tilt(self) -> "WorldVelocityConfig":
        if self.ground_plane and self.tilt_bias_std is None:
            raise ValueError("ground_plane measures the tilt bias: it needs tilt_bias_std (set ground_plane: false to "
                             "leave the state out)")
        return self


class GeometryMemoryConfig(Section):
    """What the drone has seen near its plan, kept after it left the view (issue 23, docs/control.md, "Geometry
    memory"): every frame the nearest point of each cell of the obstacle grid (not only the corridor's top-K, and
    only where the depth is a measurement or an interpolation) goes into a voxel memory in T, moved at w = v_T − v_W
    like any static point; each control tick's NMPC gets, beside the frame's TTC points, the remembered points nearest
    to its planned path. A point's position relative to the drone drifts by the error of v_W integrated over its age,
    so its std grows as σ(v_W)·age; it is dropped when that std passes max_position_std_m, when the camera sees
    through it, when it is older than max_age_s or farther than max_range_m."""

    enabled: bool = Field(
        False,
        description="Remember the seen geometry and hand the NMPC the points along its plan (opt-in: on 30 untouched "
        "urban-maze seeds it changed nothing measurable beside the IMU prior and cost 30 % of the fast mode's "
        "speed, docs/control.md, 'Geometry memory'). With it on, set control.nmpc.max_obstacles to 16.")
    points: int = Field(
        6, ge=0, le=50,
        description="Remembered points handed to the NMPC beside the frame's TTC points (control.nmpc.max_obstacles "
        "must hold both: perception.obstacles.k + points).")
    voxel_m: float = Field(
        0.25, gt=0, le=5,
        description="The memory keeps the newest point per voxel of this size (m): about the drone's radius, so a "
        "thin pole keeps a point.")
    max_range_m: float = Field(
        15.0, gt=0, le=100,
        description="Points farther than this from the drone are neither stored nor kept (m): the 2 s horizon at "
        "6 m/s plus the CBF radius is 13 m.")
    max_age_s: float = Field(
        4.0, gt=0, le=60,
        description="A point older than this is dropped (s): twice the NMPC's 2 s horizon; the std bound below "
        "usually drops it first.")
    max_position_std_m: float = Field(
        1.0, gt=0, le=10,
        description="A point whose position std σ passes this is dropped (m): beyond the CBF radius (1 m) it is no "
        "longer known where it constrains. σ grows by the world-velocity filter's largest std (m/s) every second "
        "(the error of v_W integrated over the point's age); a handed-over point is moved σ toward the drone, so "
        "that the barrier holds the CBF radius from where it may be.")
    select_margin_m: float = Field(
        1.0, ge=0, le=20,
        description="Only points within control.nmpc.cbf_radius_m + this of the planned path (or of the drone, "
        "without a plan) are candidates (m), as perception.obstacles.plan_margin_m.")
    spacing_m: float = Field(
        0.75, ge=0, le=10,
        description="Handed-over points are at least this far from each other and from the frame's TTC points (m): "
        "six points on one wall would leave its other end unconstrained.")
    carve_margin_m: float = Field(
        0.5, ge=0, le=10,
        description="A remembered point in view is dropped where the depth around its pixel (±2 px) lies beyond it by "
        "more than this plus twice its std (m): the camera sees through it (it moved, or it was placed wrong).")
    min_hits: int = Field(
        2, ge=1, le=100,
        description="Only a voxel seen in at least this many frames is handed over: a cell's nearest pixel is the "
        "low tail of its depth noise, which lands somewhere else in every frame (far ground came out 0.5–0.9 m "
        "above the ground estimate in the corner trial); a wall or a pole is seen where it was.")
    max_stored: int = Field(4000, ge=1, le=100000, description="Stored points at most; the oldest go first.")


class PipelineConfig(Section):
    """Orchestration of the onboard loop (docs/simulation.md, "The onboard pipeline")."""

    d_safe_m: Optional[float] = Field(
        None, gt=0, le=100,
        description="Horizontal distance kept from the target (m); None: config.control.reference.d_safe_m.")
    vertical_offset_m: Optional[float] = Field(
        None, ge=-50, le=100,
        description="Height above the target (m); None: config.control.reference.vertical_offset_m.")
    gate_m: float = Field(
        2.0, gt=0, le=100,
        description="3-D association gate around the predicted target position (m), fresh track.")
    gate_growth_mps: float = Field(
        3.0, ge=0, le=100,
        description="The gate grows by this much per second without an accepted measurement (m/s).")
    gate_max_m: float = Field(8.0, gt=0, le=200, description="Largest association gate (m).")
    gate_stale_m: float = Field(
        15.0, gt=0, le=500,
        description="Association gate once the estimate is stale (m), centred on the last accepted position instead"
        " of the drifting prediction: the hovering drone falls behind the target by up to its speed × "
        "the time lost.")
    seed_frames: int = Field(
        2, ge=1, le=100,
        description="Consecutive consistent full-frame detections needed to acquire the target.")
    seed_consistency_m: float = Field(
        1.5, gt=0, le=100,
        description="Two seed detections are consistent when their positions in T differ by less than this (m).")
    hold_vz_gain: float = Field(
        1.0, ge=0, le=20,
        description="Vertical-speed damping in the hold behaviour (1/s), on the world-velocity filter's v_W,z.")
    hold_attitude_gain: float = Field(
        4.0, gt=0, le=50,
        description="Level-attitude gain in the hold behaviour (rad/s per rad).")
    hold_thrust_band: float = Field(
        0.1, ge=0, le=1,
        description="The hold's vertical-speed damping changes the thrust by at most this fraction of hover thrust.")
    hold_yaw_to_last_bearing: bool = Field(
        True,
        description="In the hold behaviour, yaw toward the target's bearing at the last accepted measurement (the "
        "camera keeps looking where the target went out of view) instead of keeping the current yaw.")
    hold_max_yaw_rate: float = Field(
        1.5, gt=0, le=20,
        description="Largest yaw rate commanded by the hold behaviour (rad/s).")
    hold_brake_accel_mps2: float = Field(
        3.0, ge=0, le=20,
        description="In the hold behaviour, brake the drone's velocity over the ground (the world-velocity filter's"
        " v_W) at most this hard (m/s²; 3 is PX4's MPC_ACC_HOR, a tilt of 17°); 0: hold level and coast (the "
        "earlier behaviour).")
    hold_brake_after_s: float = Field(
        2.0, ge=0, le=60,
        description="The brake starts this long into a hold (s; the hold itself starts stale_after_s after the last "
        "accepted measurement): before it the hold is level and the drone keeps its way, so a target lost for a "
        "moment is re-acquired ahead of it (the realistic detector's misses come in episodes of seconds); after it "
        "a long loss is stopped rather than flown on.")
    hold_brake_gain: float = Field(
        1.0, gt=0, le=20,
        description="Braking acceleration per unit velocity over the ground (1/s), below hold_brake_accel_mps2.")
    hold_brake_std_max_mps: float = Field(
        1.0, gt=0, le=100,
        description="Brake only while the world-velocity filter's horizontal std is at most this (m/s): braking on a "
        "velocity that is not known would drive the drone; level attitude otherwise.")
    min_box_size_m: vector(2,
        "Boxes narrower / shorter than this at their depth (w·z/fx, h·z/fy) are slivers, not a target "
        "(m).") = [0.15, 0.3]
    size_consistency_ratio: Optional[float] = Field(
        0.35, gt=0, le=1,
        description="While tracking, a box whose width and height at its depth are both below this fraction of the "
        "target's tracked metric size is not the target (None: no check). A decoy's sliver seen beside the "
        "target takes its depth from the target's pixels and lands inside the 3-D gate "
        "(building-transition: 6 × 20 px boxes against the target's 60 × 130 px).")
    merge_overlap: Optional[float] = Field(
        0.5, gt=0, le=1,
        description="While tracking with a learnt target size, boxes of one object are resolved before the "
        "association (nova.pipeline.association, \"Split and duplicate boxes\"): two boxes belong together when "
        "their intersection covers this fraction of the smaller one (a duplicate, a part inside the whole), or "
        "when they are stacked parts (columns overlapping by this fraction of the narrower, rows touching); "
        "None: no merging.")
    merge_depth_m: float = Field(
        1.0, gt=0, le=50,
        description="…and their histogram depths differ by less than this (m): a box in front of or behind the "
        "target is another object.")
    occlusion_depth_m: Optional[float] = Field(
        0.5, gt=0, le=50,
        description="A detection whose box overlaps another detection at its depth or nearer is ranged again "
        "without that detection's pixels; when the box's own pixels then lie farther by more than this (m), its "
        "first depth was the occluder's (a decoy crossing in front of the target) and the farther one is used; "
        "with too few of its own pixels left it has no depth (nova.pipeline.association.occlusion_aware_ranges). "
        "None: the box's histogram mode as it is.")
    other_objects_s: Optional[float] = Field(
        None, gt=0, le=10,
        description="While tracking, the detections beside the target (decoys, bystanders) are kept as short tracks "
        "in T for this long after their last sighting (s), moved between sightings with the static world's "
        "velocity in T; a candidate nearer to such a track's prediction than to the target's, and farther than "
        "other_objects_min_m from the target's, is that other object, not the target (a bystander beside a target "
        "the detector missed on one frame). None: off (nova.pipeline.association.OtherObjects). Off by default: "
        "with the realistic detector's false boxes and split parts it loses the target (forest-trail detection 91 % "
        "→ 6 %; docs/simulation.md, \"Whole missions with a degraded motor, a crossing decoy\").")
    other_objects_min_m: float = Field(
        0.5, ge=0, le=20,
        description="A candidate this close to the target's prediction (m) is always the target's; a detection this "
        "close to the chosen one is not another object (a duplicate or part of the target's box).")
    merge_size_tolerance: float = Field(
        0.15, ge=0, le=5,
        description="Among a group's boxes and their union, the one whose metric size matches the target's best "
        "(|log w/W| + |log h/H|) is kept; those within this much of the best match are equally good and "
        "the most confident of them wins.")
    image_corridor_exclusions: bool = Field(
        True,
        description="The seed's image corridors (perception.obstacles.corridor 'optical_axis', 'velocity') leave out, "
        "pixel by pixel before the cell minima and the top-K, what the plan corridor leaves out: the ground, the "
        "target's sphere and box, and completed depth where the completion polynomial extrapolates (the sky "
        "beyond the stereo range). Without it, at 60 km/h 4–8 m above a trail, ground points 0.4–1.4 m up and "
        "extrapolated depth 6–7 m beyond the target reached the NMPC with CBF slacks up to 360 and pushed the drone "
        "0.55 m toward a tree it never saw. False: the seed's (these points filtered after the top-K only, "
        "extrapolated depth kept; docs/control.md, 'Phantom points in the seed's corridor').")
    ground_margin_sigmas: float = Field(
        3.0, ge=0, le=10,
        description="Where the pixels are excluded before the top-K (the plan corridor, image_corridor_exclusions, "
        "the geometry memory): a pixel is ground below ground_margin_m plus this many std of its stereo depth's "
        "error along its ray, k D² σ_disp |r_z| / (f_x B) (camera.disparity_std_px). The top-K take each cell's "
        "nearest pixel: on the ground at range, the one whose depth erred most toward the camera, i.e. upward "
        "(0.4–1.4 m above the ground estimate about 11 m away, a trail at 60 km/h); 3 std: a cell of ≈ 1000 pixels has its "
        "extreme near 3.2 std. 0: a level threshold (docs/control.md, 'Phantom points in the seed's corridor').")
    target_exclusion_m: float = Field(
        2.5, ge=0, le=50,
        description="Obstacle points within this distance of the target (T's origin) are the target itself (the "
        "mannequin, the ATV under it): they move with the target, not at w like the static world, and "
        "remembered and moved at w they became a stream of phantom points between the drone and the "
        "target (m; 0: keep them).")
    ground_margin_m: Optional[float] = Field(
        0.5, ge=-10, le=10,
        description="Obstacle points lower than this above the ground estimate are ground, not obstacles (m); None:"
        " keep all.")
    use_world_velocity: bool = Field(
        True,
        description="Obstacles from the world-velocity estimate: TTC with v_W, static points moving at w = v_T − "
        "v_W in T. False: the earlier behaviour (TTC with v_T, points held static in T), for ablations.")
    world_velocity: WorldVelocityConfig = Field(
        WorldVelocityConfig(),
        description="The drone's world-velocity filter (IMU + depth odometry, docs/estimation.md).")
    obstacle_memory_s: float = Field(
        1.0, ge=0, le=10,
        description="Keep obstacle points this long (s), moved at w in T, nearest max_obstacles first (0: only the "
        "last frame's points). The corridor drops a post once the drone sidesteps it; remembered, it "
        "still constrains the NMPC.")
    geometry_memory: GeometryMemoryConfig = Field(
        GeometryMemoryConfig(),
        description="The seen geometry along the NMPC's plan, kept after it left the view (issue 23; off by default).")
    obstacle_memory_max_speed_mps: float = Field(
        5.0, ge=0, le=200,
        description="Remember points only while the world-velocity estimate is below this speed (m/s): the depth "
        "odometry tracks v_W to 0.05–0.2 m/s at low speed but under-estimates it along track at speed, "
        "and points moved with a wrong w became phantom obstacles (always on: 4 of 16 mission runs lost"
        " the target or collided, docs/estimation.md). With 0.5 s odometry pairs, 30 m/s still raised the "
        "peak effort of forest-trail and elevated-tracking to 23–27 m/s² (from 6–12).")
    odometry_window_s: float = Field(
        0.7, ge=0, le=5,
        description="Depth odometry runs between frames this far apart (s; the first frame at least this much after "
        "the last pair's second one, which becomes the next pair's first): 21 frames' motion against the "
        "same stereo noise. Consecutive 30 Hz pairs (0) moved 0.1–0.2 m against noise of that size, and "
        "their along-track estimate stuck near the guess (v_W RMSE 2.4 m/s in urban-maze, "
        "docs/estimation.md).")
    odometry_max_displacement_m: Optional[float] = Field(
        1.25, gt=0, le=100,
        description="A pair also ends, before odometry_window_s, once the world-velocity estimate has moved the "
        "drone this far (m) and odometry_min_window_s has passed: at 6 m/s a 0.7 s pair moved 4–5 m in "
        "corridors whose walls were 4–5 m deep, and 85–92 % of frame 0's points had left frame 1's view "
        "(too_few_points in 62 of 99 pairs of urban-maze seed 1). 0.75 m: the along-track estimate sticks "
        "to its guess; 1.0–1.25 m measured best (docs/estimation.md). None: the window only.")
    odometry_min_window_s: float = Field(
        0.1, ge=0, le=5,
        description="The shortest pair that odometry_max_displacement_m may end (s).")
    odometry_exclude_margin: float = Field(
        0.25, ge=0, le=5,
        description="The target's box, grown by this fraction per side, is left out of the depth odometry (it "
        "moves).")
    truncation_tol: vector(2,
        "A box side within (px + fraction of the box's size) of the crop's border is cut by it: the box"
        " is completed from the target's metric size before its centre is back-projected (see "
        ":func:`nova.pipeline.association.complete_box`).") = [2.0, 0.05]
    size_alpha: float = Field(
        0.2, gt=0, le=1,
        description="Smoothing of the target's metric size (w·z/fx, h·z/fy) over accepted, uncut boxes.")

    @model_validator(mode="after")
    def _pairs(self) -> "PipelineConfig":
        if min(self.min_box_size_m) < 0 or min(self.truncation_tol) < 0:
            raise ValueError("min_box_size_m and truncation_tol entries must be >= 0")
        if self.gate_max_m < self.gate_m:
            raise ValueError(f"gate_max_m ({self.gate_max_m}) must be >= gate_m ({self.gate_m})")
        wv = self.world_velocity
        if self.odometry_window_s > min(wv.max_pair_dt_s, wv.history_s):
            raise ValueError(f"odometry_window_s ({self.odometry_window_s}) must be <= world_velocity.max_pair_dt_s "
                             f"({wv.max_pair_dt_s}) and world_velocity.history_s ({wv.history_s})")
        return self
