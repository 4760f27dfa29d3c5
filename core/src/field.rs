//! The fields of a scenario that a problem can be about, typed: the core names every
//! problem by one of these, never by a path; the file format maps each back to its JSON
//! path. Also the scenario's parts ([`Part`]), by which a caller says which it could not
//! read ([`StandIns`]).

/// A field of the vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VehicleField {
    /// Mass.
    Mass,
    /// Inertia matrix.
    Inertia,
    /// Gravity.
    Gravity,
    /// Collision radius.
    CollisionRadius,
    /// Linear drag coefficient, one body axis.
    DragLinear(usize),
    /// Quadratic drag coefficient, one body axis.
    DragQuadratic(usize),
    /// Lowest thrust.
    ThrustMin,
    /// Highest thrust.
    ThrustMax,
    /// Torque limit, one axis.
    TorqueMax(usize),
    /// The rotor list as a whole (count, layout).
    Rotors,
    /// One coordinate (axis) of one rotor's position.
    RotorPosition(usize, usize),
    /// k_f.
    RotorThrustCoefficient,
    /// k_m.
    RotorMomentCoefficient,
    /// ω_min.
    RotorSpeedMin,
    /// ω_max.
    RotorSpeedMax,
    /// The motors' rise time constant.
    MotorRise,
    /// The motors' fall time constant.
    MotorFall,
    /// The ground effect's rotor radius.
    GroundEffectRadius,
    /// The ground effect's rotor spacing.
    GroundEffectSpacing,
    /// Rotor drag, one body axis.
    RotorDrag(usize),
    /// The ceiling effect's rotor radius.
    CeilingRadius,
    /// The ceiling's z.
    CeilingZ,
}

/// A field of the initial state (with the axis).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InitialField {
    /// Position.
    Position(usize),
    /// Velocity.
    Velocity(usize),
    /// Euler angles.
    Euler(usize),
    /// Body rates.
    Omega(usize),
    /// The start point as a whole (a cross-part rule: inside an obstacle).
    StartPoint,
}

/// A field of either planner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlannerField {
    /// Goal position, one axis.
    Goal(usize),
    /// Whole goal position (a cross-field rule: inside an obstacle).
    GoalPoint,
    /// Final heading (polynomial).
    GoalYaw,
    /// Duration of the motion (polynomial).
    ArrivalTime,
    /// Start of the motion (polynomial).
    StartTime,
    /// k_a.
    KAttractive,
    /// k_r.
    KRepulsive,
    /// η0.
    Influence,
    /// γ.
    Gamma,
    /// τ_f (continuous filter).
    FilterTimeConstant,
    /// α (the report's discrete EMA).
    FilterAlpha,
    /// k_d (acceleration use).
    Damping,
    /// Constant heading.
    YawConstant,
    /// Speed below which the heading is held.
    YawMinSpeed,
    /// Stuck detector: dwell.
    StuckDwell,
    /// Stuck detector: force threshold.
    StuckForce,
    /// Stuck detector: progress threshold.
    StuckProgress,
    /// Stuck detector: distance to the goal.
    StuckGoalDistance,
    /// Escape: walk duration.
    EscapeDuration,
    /// Escape: walk speed.
    EscapeSpeed,
    /// Escape: attempts.
    EscapeAttempts,
    /// Escape: tangential gain.
    EscapeGain,
    /// The waypoint list as a whole (its count).
    Waypoints,
    /// One waypoint's position, one axis (the polynomial's).
    WaypointPosition(usize, usize),
    /// One of the field's waypoints, one axis.
    ApfWaypoint(usize, usize),
    /// One waypoint's heading.
    WaypointYaw(usize),
    /// The duration of the leg that ends at one waypoint.
    WaypointDuration(usize),
    /// The distance to a field's waypoint at which it moves on to the next.
    SwitchRadius,
    /// One waypoint's position as a whole (repeated, inside an obstacle).
    WaypointPoint(usize),
    /// One of the field's waypoints as a whole (inside an obstacle).
    ApfWaypointPoint(usize),
    /// One waypoint's pinned velocity, one axis (minimum snap).
    WaypointVelocity(usize, usize),
    /// One waypoint's pinned acceleration, one axis (minimum snap).
    WaypointAcceleration(usize, usize),
    /// One waypoint's pinned velocity as a whole (above the speed bound).
    WaypointPinnedVelocity(usize),
    /// One waypoint's pinned acceleration as a whole (above the acceleration bound).
    WaypointPinnedAcceleration(usize),
    /// The speed bound of a minimum-snap reference.
    MaxSpeed,
    /// The acceleration bound of a minimum-snap reference.
    MaxAcceleration,
    /// The sample times as a whole (their count).
    SampleTimes,
    /// One sample's time.
    SampleTime(usize),
    /// The sampled positions as a whole (their count).
    SamplePositions,
    /// One sample's position, one axis.
    SamplePosition(usize, usize),
    /// One sample's position as a whole (inside an obstacle).
    SamplePoint(usize),
    /// The sampled headings as a whole (their count).
    SampleYaws,
    /// One sample's heading.
    SampleYaw(usize),
    /// The sampled velocities as a whole (their count).
    SampleVelocities,
    /// One sample's velocity, one axis.
    SampleVelocity(usize, usize),
    /// The sampled accelerations as a whole (their count).
    SampleAccelerations,
    /// One sample's acceleration, one axis.
    SampleAcceleration(usize, usize),
}

/// A field of a solid shape (cylinder, sphere, box).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolidField {
    /// Cylinder axis, one of x and y.
    CenterXy(usize),
    /// Sphere centre, one axis.
    Center(usize),
    /// Radius.
    Radius,
    /// Cylinder height.
    Height,
    /// Box's smallest corner, one axis.
    Min(usize),
    /// Box's largest corner, one axis.
    Max(usize),
}

/// A field of an obstacle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObstacleField {
    /// The solid itself.
    Solid(SolidField),
    /// The solid a sampled cloud was sampled from.
    SampledSolid(SolidField),
    /// The shape a cloud was sampled from, as a whole (it must be a solid).
    SampledShape,
    /// The sampling's spacing.
    Spacing,
    /// The explicit points, as a list.
    Points,
    /// One explicit point, one axis.
    Point(usize, usize),
    /// Per-obstacle k_r.
    KRepulsive,
    /// Per-obstacle η0.
    Influence,
}

/// A field of one wrench disturbance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DisturbanceField {
    /// Force, one axis.
    Force(usize),
    /// Torque, one axis.
    Torque(usize),
    /// A step's on time.
    On,
    /// A step's off time.
    Off,
    /// A ramp's start.
    Start,
    /// A ramp's end.
    End,
    /// A sinusoid's frequency, one axis.
    Frequency(usize),
    /// A sinusoid's phase, one axis.
    Phase(usize),
}

/// A field of the wind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WindField {
    /// The mean wind, one axis.
    Mean(usize),
    /// A gust's start, by gust index.
    GustStart(usize),
    /// A gust's length.
    GustLength(usize),
    /// A gust's amplitude, (gust, axis).
    GustAmplitude(usize, usize),
    /// The turbulence's W₂₀.
    W20,
    /// The turbulence's altitude.
    Altitude,
    /// The turbulence's airspeed.
    Airspeed,
}

/// A field of the estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EstimatorField {
    /// r.
    Order,
    /// c₀.
    C0,
}

/// A field of the simulation settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimulationField {
    /// Step.
    Dt,
    /// Simulated time.
    Duration,
    /// Output rate.
    OutputRate,
    /// Goal tolerance.
    GoalTolerance,
}

/// A field of the controller's model of the vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelField {
    /// Mass.
    Mass,
    /// Inertia matrix.
    Inertia,
    /// Gravity.
    Gravity,
    /// The allocation's thrust coefficient.
    ThrustCoefficient,
    /// The allocation's drag-moment coefficient.
    MomentCoefficient,
    /// The allocation's rotor layout as a whole.
    Layout,
    /// A believed hub position's axis (rotor index, axis 0–2).
    RotorPosition(usize, usize),
}

/// A field of the sensors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorField {
    /// The IMU's rate.
    ImuRate,
    /// The gyroscope's noise density.
    GyroNoise,
    /// The gyroscope's bias random walk.
    GyroWalk,
    /// The gyroscope's initial bias, one axis.
    GyroBias(usize),
    /// The accelerometer's noise density.
    AccelNoise,
    /// The accelerometer's bias random walk.
    AccelWalk,
    /// The accelerometer's initial bias, one axis.
    AccelBias(usize),
    /// The position sensor's rate.
    PositionRate,
    /// The position sensor's noise.
    PositionNoise,
    /// The position sensor's attitude noise.
    AttitudeNoise,
    /// The position sensor's latency.
    Latency,
    /// The position sensor's dropout probability.
    Dropout,
}

/// A field of the state estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StateEstimatorField {
    /// Its kind (a cross-part rule: the sensors it needs).
    Kind,
    /// The prior's position σ.
    InitialPosition,
    /// The prior's velocity σ.
    InitialVelocity,
    /// The prior's attitude σ.
    InitialAttitude,
    /// The prior's accelerometer bias σ.
    InitialAccelBias,
    /// The prior's gyroscope bias σ.
    InitialGyroBias,
    /// The scale on the sensors' noise.
    NoiseScale,
    /// The covariance's propagation rate.
    PredictionRate,
    /// The complementary filter's k_P.
    AttitudeGain,
    /// The complementary filter's k_I.
    BiasGain,
    /// The complementary filter's position bandwidth.
    PositionBandwidth,
}

/// The field a problem is about, anywhere in a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// The name.
    Name,
    /// The vehicle.
    Vehicle(VehicleField),
    /// The initial state.
    Initial(InitialField),
    /// The planner.
    Planner(PlannerField),
    /// The list of obstacles.
    Obstacles,
    /// One obstacle, by index.
    Obstacle(usize, ObstacleField),
    /// The simulation settings.
    Simulation(SimulationField),
    /// One wrench disturbance, by index.
    Disturbance(usize, DisturbanceField),
    /// The wind.
    Wind(WindField),
    /// The estimator.
    Estimator(EstimatorField),
    /// The controller's compensation switch (a cross-part rule: it needs an estimator).
    Compensation,
    /// The controller's model of the vehicle.
    Model(ModelField),
    /// The sensors.
    Sensor(SensorField),
    /// The state estimator.
    StateEstimator(StateEstimatorField),
}

/// A section of a scenario, as [`StandIns`] names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// The name and description.
    Name,
    /// The vehicle (and its rotors).
    Vehicle,
    /// The initial state.
    Initial,
    /// The planner.
    Planner,
    /// The obstacles and the ground.
    Obstacles,
    /// The controller (and its model of the vehicle).
    Controller,
    /// The simulation settings.
    Simulation,
    /// The wrench disturbances and the wind.
    Disturbances,
    /// The wrench estimator.
    Estimator,
    /// The sensors.
    Sensors,
    /// The state estimator.
    StateEstimator,
}

/// The parts a caller could not read and replaced with valid stand-ins (its defaults) so
/// that the rest can still be checked: a rule that spans parts is left out when it reads a
/// stand-in (its verdict would be on the stand-in, not on what was written). A part's own
/// rules still run on its stand-in and find nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StandIns(u16);

impl StandIns {
    /// Every part is the caller's own.
    pub const NONE: StandIns = StandIns(0);

    /// These stand-ins and `part`.
    #[must_use]
    pub fn with(self, part: Part) -> StandIns {
        StandIns(self.0 | 1 << part as u16)
    }

    /// Whether `part` is a stand-in.
    pub fn contains(self, part: Part) -> bool {
        self.0 & 1 << part as u16 != 0
    }
}
