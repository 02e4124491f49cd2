//! The agents: an ant (a ball torso and four two-joint legs, 8 actuators) and a humanoid-like
//! biped (16 actuators).
//!
//! Every joint is a rapier impulse joint whose free axes carry a position motor (an implicit
//! PD servo solved inside the constraint solver, so stiff gains stay stable at a large step).
//! An action `a ∈ [-1, 1]` on a joint axis sets the motor's target angle to `a · range`, where
//! angle 0 is the stance the body is built in: a zero action holds the stance. Motors are
//! acceleration-based (rapier's default model: the gains scale with the bodies' masses) and
//! bounded by a maximum force, so a body can be pushed over. No joint limits: the targets are
//! bounded by construction, and limits would add constraint rows to every step.

use rapier3d::prelude::*;

use super::Shape;
use super::world::{World, agent_groups, capsule_between};

/// One actuated joint axis.
#[derive(Clone, Debug)]
pub(crate) struct Dof {
    pub joint: ImpulseJointHandle,
    /// `AngX` or `AngY` of the joint frame.
    pub axis: JointAxis,
    pub parent: RigidBodyHandle,
    pub child: RigidBodyHandle,
    /// The axis in the parent's local frame.
    pub local_axis: Vector,
    /// The largest target angle, in radians.
    pub range: f32,
}

/// Motor gains of one body type.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Servo {
    pub stiffness: f32,
    pub damping: f32,
    pub max_force: f32,
}

/// Both bodies' servo gains.
const SERVO: Servo = Servo {
    stiffness: 1.0e5,
    damping: 600.0,
    max_force: 2000.0,
};

/// One player's articulated body.
#[derive(Clone, Debug)]
pub(crate) struct Agent {
    pub torso: RigidBodyHandle,
    pub bodies: Vec<RigidBodyHandle>,
    pub dofs: Vec<Dof>,
    pub motors: Motors,
}

/// The motors an agent's joints carry, resolved from its body's servo and a [`Drive`].
#[derive(Clone, Copy, Debug)]
pub(crate) enum Motors {
    Servo(Servo),
    /// Torque motors of this many N·m at `|a| = 1`.
    Torque(f32),
}

impl Motors {
    fn new(servo: Servo, drive: Drive) -> Motors {
        drive.map_or(Motors::Servo(servo), Motors::Torque)
    }
}

/// How an agent's joints are driven.
///
/// - **Servo** (`None`, the default): each axis's position motor tracks the target angle
///   `a · range`; a zero action holds the stance at full strength.
/// - **Torque** (`Some(G)`, gym-compete's `<motor gear="G">`): an action `a` applies a torque of
///   `a · G` N·m on its axis, and each axis is limited to `±range` around the stance, so a zero
///   action leaves the body limp, resting on its limits, as a zero-torque MuJoCo body does.
///   Rapier has no torque actuator on a joint, so it is a force-based velocity motor whose
///   target speed is out of reach ([`TORQUE_SPEED`]) and whose maximum force is `|a| · G`:
///   the motor always saturates, so it applies exactly that torque, solved implicitly.
pub(crate) type Drive = Option<f32>;

/// The torque motor's target speed (rad/s): far above anything a joint reaches inside its
/// limits, so the motor's force always saturates at its maximum.
const TORQUE_SPEED: f32 = 1.0e3;
/// The torque motor's velocity gain: large, for the same reason.
const TORQUE_GAIN: f32 = 1.0e6;

/// Where an agent is built: its position on the ground and heading.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Placement {
    pub x: f32,
    pub y: f32,
    pub yaw: f32,
}

impl Placement {
    fn rotation(self) -> Rotation {
        Rotation::from_rotation_z(self.yaw)
    }
    /// A point in the agent's frame (x forward, z up, origin on the ground) to world.
    fn to_world(self, p: Vector) -> Vector {
        self.rotation() * p + Vector::new(self.x, self.y, 0.0)
    }
}

/// Builds bodies in the agent's frame.
struct Builder<'w> {
    world: &'w mut World,
    place: Placement,
    player: usize,
    motors: Motors,
    density: f32,
    bodies: Vec<RigidBodyHandle>,
    /// Each body's origin, in the agent frame.
    origins: Vec<Vector>,
    dofs: Vec<Dof>,
}

impl Builder<'_> {
    /// A dynamic body with origin `origin` (agent frame); returns its index.
    fn body(&mut self, origin: Vector) -> usize {
        let pose = Pose::from_parts(self.place.to_world(origin), self.place.rotation());
        let h = self.world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(pose)
                // Sleeping bodies ignore their motors.
                .can_sleep(false)
                .angular_damping(0.1),
        );
        self.bodies.push(h);
        self.origins.push(origin);
        self.bodies.len() - 1
    }

    /// A capsule from `a` to `b` (agent frame) on body `i`.
    fn capsule(&mut self, i: usize, a: Vector, b: Vector, r: f32) {
        let o = self.origins[i];
        let (c, size) = capsule_between(a - o, b - o, r);
        let c = c
            .density(self.density)
            .friction(1.0)
            .collision_groups(agent_groups(self.player))
            .build();
        self.world
            .attach(self.bodies[i], c, Some(self.player), Shape::Capsule, size);
    }

    fn ball(&mut self, i: usize, center: Vector, r: f32) {
        let o = self.origins[i];
        let c = ColliderBuilder::ball(r)
            .translation(center - o)
            .density(self.density)
            .friction(1.0)
            .collision_groups(agent_groups(self.player))
            .build();
        self.world
            .attach(self.bodies[i], c, Some(self.player), Shape::Ball, vec![r]);
    }

    fn cuboid(&mut self, i: usize, center: Vector, half: Vector) {
        let o = self.origins[i];
        let c = ColliderBuilder::cuboid(half.x, half.y, half.z)
            .translation(center - o)
            .density(self.density)
            .friction(1.0)
            .collision_groups(agent_groups(self.player))
            .build();
        self.world.attach(
            self.bodies[i],
            c,
            Some(self.player),
            Shape::Box,
            vec![half.x, half.y, half.z],
        );
    }

    /// A joint between bodies `parent` and `child` at `anchor` (agent frame) with one or two
    /// actuated axes (agent frame, orthogonal), each with its target range.
    fn joint(&mut self, parent: usize, child: usize, anchor: Vector, axes: &[(Vector, f32)]) {
        let frame = match axes {
            [(a, _)] => Rotation::from_rotation_arc(Vector::X, *a),
            [(a, _), (b, _)] => Rotation::from_mat3(&Mat3::from_cols(*a, *b, a.cross(*b))),
            _ => unreachable!("one or two axes per joint"),
        };
        let mut locked = JointAxesMask::LIN_AXES | JointAxesMask::ANG_Z;
        if axes.len() == 1 {
            locked |= JointAxesMask::ANG_Y;
        }
        let frame1 = Pose::from_parts(anchor - self.origins[parent], frame);
        let frame2 = Pose::from_parts(anchor - self.origins[child], frame);
        let mut b = GenericJointBuilder::new(locked)
            .local_frame1(frame1)
            .local_frame2(frame2)
            .contacts_enabled(false);
        let free = [JointAxis::AngX, JointAxis::AngY];
        for (k, (_, range)) in axes.iter().enumerate() {
            b = match self.motors {
                Motors::Servo(servo) => b
                    .motor_position(free[k], 0.0, servo.stiffness, servo.damping)
                    .motor_max_force(free[k], servo.max_force),
                Motors::Torque(_) => b
                    .limits(free[k], [-range, *range])
                    .motor_model(free[k], MotorModel::ForceBased)
                    .motor_velocity(free[k], 0.0, TORQUE_GAIN)
                    .motor_max_force(free[k], 0.0),
            };
        }
        let h = self.world.impulse_joints.insert(
            self.bodies[parent],
            self.bodies[child],
            b.build(),
            true,
        );
        for (k, (a, range)) in axes.iter().enumerate() {
            self.dofs.push(Dof {
                joint: h,
                axis: free[k],
                parent: self.bodies[parent],
                child: self.bodies[child],
                local_axis: *a,
                range: *range,
            });
        }
    }

    fn finish(self) -> Agent {
        Agent {
            torso: self.bodies[0],
            bodies: self.bodies,
            dofs: self.dofs,
            motors: self.motors,
        }
    }
}

/// The ant's actuators: hip and knee of each of its four legs.
pub(crate) const ANT_ACTUATORS: usize = 8;
/// The humanoid's actuators.
pub(crate) const HUMAN_ACTUATORS: usize = 16;

/// Ant dimensions (metres).
pub(crate) const ANT_TORSO_RADIUS: f32 = 0.25;
const ANT_THIGH: f32 = 0.28;
const ANT_SHIN: f32 = 0.42;
const ANT_LEG_RADIUS: f32 = 0.07;
/// The shin's stance angle below the horizontal.
const ANT_KNEE_DROP: f32 = 1.0;
/// How far a knee bends either way from its stance (rad). gym-compete's ant
/// (`assets/ant_body.xml`) bends its ankles within 30-70° below the horizontal, where its
/// torso stays above `SumoEnv._is_fallen`'s limit. Our shorter shin keeps its torso above
/// that limit (0.3 m) over ±0.2 rad (11°) around its 57° stance, at 0.33 m with every knee
/// bent flat (0.31 m at ±0.25 rad, below the limit at ±0.3): at the ±0.6 rad it had before,
/// an ant bending its knees flat sat its torso at 0.24 m and lost by itself.
const ANT_KNEE_RANGE: f32 = 0.2;

/// The ant's torso height in its stance.
pub(crate) fn ant_stance_height() -> f32 {
    ANT_SHIN * ANT_KNEE_DROP.sin() + ANT_LEG_RADIUS + 0.01
}

/// How far the ant reaches horizontally from its torso's centre in its stance: hip offset,
/// thigh, the shin's horizontal run and the leg's radius (0.78 m).
pub(crate) fn ant_reach() -> f32 {
    ANT_TORSO_RADIUS * 0.8 + ANT_THIGH + ANT_SHIN * ANT_KNEE_DROP.cos() + ANT_LEG_RADIUS
}

/// An ant: a ball torso, four legs at the diagonals, each a thigh on a hip (yaw, ±0.5 rad) and
/// a shin on a knee (pitch, ±0.2 rad: `ANT_KNEE_RANGE`). 9 bodies, 8 actuators, in the order
/// hip₀, knee₀, hip₁, knee₁, … with legs at headings 45°, 135°, 225°, 315°.
pub(crate) fn ant(world: &mut World, player: usize, place: Placement, torque: Drive) -> Agent {
    let mut b = Builder {
        world,
        place,
        player,
        motors: Motors::new(SERVO, torque),
        density: 500.0,
        bodies: Vec::new(),
        origins: Vec::new(),
        dofs: Vec::new(),
    };
    let h = ant_stance_height();
    let c = Vector::new(0.0, 0.0, h);
    let torso = b.body(c);
    b.ball(torso, c, ANT_TORSO_RADIUS);
    for leg in 0..4 {
        let phi = std::f32::consts::FRAC_PI_4 + std::f32::consts::FRAC_PI_2 * leg as f32;
        let d = Vector::new(phi.cos(), phi.sin(), 0.0);
        let hip = c + d * (ANT_TORSO_RADIUS * 0.8);
        let knee = hip + d * ANT_THIGH;
        let foot = knee + d * (ANT_SHIN * ANT_KNEE_DROP.cos())
            - Vector::Z * (ANT_SHIN * ANT_KNEE_DROP.sin());
        let thigh = b.body(hip);
        b.capsule(thigh, hip, knee, ANT_LEG_RADIUS);
        b.joint(torso, thigh, hip, &[(Vector::Z, 0.5)]);
        let shin = b.body(knee);
        b.capsule(shin, knee, foot, ANT_LEG_RADIUS);
        b.joint(thigh, shin, knee, &[(Vector::Z.cross(d), ANT_KNEE_RANGE)]);
    }
    b.finish()
}

/// The humanoid's torso (chest) height in its stance.
pub(crate) const HUMAN_TORSO_HEIGHT: f32 = 1.2;

/// How far the humanoid reaches horizontally from its chest's axis in its stance (the
/// feet's outer corners and the arms, about 0.25 m, with a margin).
pub(crate) const HUMAN_REACH: f32 = 0.27;

/// A humanoid-like biped, facing +x in its frame: chest (with head) over a pelvis, legs of
/// thigh, shin and box foot, arms of upper arm and forearm. 12 bodies, 16 actuators, in order:
/// abdomen pitch, abdomen roll; per side (right then left): hip pitch, hip roll, knee, ankle;
/// per side: shoulder pitch, shoulder roll, elbow.
pub(crate) fn humanoid(world: &mut World, player: usize, place: Placement, torque: Drive) -> Agent {
    let mut b = Builder {
        world,
        place,
        player,
        motors: Motors::new(SERVO, torque),
        density: 1000.0,
        bodies: Vec::new(),
        origins: Vec::new(),
        dofs: Vec::new(),
    };
    let v = Vector::new;
    let (pitch, roll) = (Vector::Y, Vector::X);
    let chest = b.body(v(0.0, 0.0, HUMAN_TORSO_HEIGHT));
    b.capsule(chest, v(0.0, 0.0, 1.08), v(0.0, 0.0, 1.33), 0.1);
    b.ball(chest, v(0.0, 0.0, 1.52), 0.09);
    let pelvis = b.body(v(0.0, 0.0, 0.92));
    b.capsule(pelvis, v(0.0, -0.07, 0.92), v(0.0, 0.07, 0.92), 0.09);
    b.joint(
        chest,
        pelvis,
        v(0.0, 0.0, 0.98),
        &[(pitch, 0.6), (roll, 0.4)],
    );
    for s in [-1.0f32, 1.0] {
        let y = 0.11 * s;
        let thigh = b.body(v(0.0, y, 0.86));
        b.capsule(thigh, v(0.0, y, 0.84), v(0.0, y, 0.5), 0.06);
        b.joint(pelvis, thigh, v(0.0, y, 0.86), &[(pitch, 1.2), (roll, 0.5)]);
        let shin = b.body(v(0.0, y, 0.47));
        b.capsule(shin, v(0.0, y, 0.45), v(0.0, y, 0.13), 0.05);
        b.joint(thigh, shin, v(0.0, y, 0.47), &[(pitch, 1.2)]);
        let foot = b.body(v(0.0, y, 0.08));
        b.cuboid(foot, v(0.03, y, 0.03), v(0.15, 0.065, 0.03));
        b.joint(shin, foot, v(0.0, y, 0.08), &[(pitch, 0.6)]);
    }
    for s in [-1.0f32, 1.0] {
        let y = 0.2 * s;
        let upper = b.body(v(0.0, y, 1.3));
        b.capsule(upper, v(0.0, y, 1.27), v(0.0, y, 1.05), 0.045);
        b.joint(chest, upper, v(0.0, y, 1.3), &[(pitch, 1.5), (roll, 0.8)]);
        let fore = b.body(v(0.0, y, 1.01));
        b.capsule(fore, v(0.0, y, 0.99), v(0.0, y, 0.78), 0.04);
        b.joint(upper, fore, v(0.0, y, 1.01), &[(pitch, 1.3)]);
    }
    b.finish()
}

impl Agent {
    /// Sets every motor from a clipped action in `[-1, 1]^d`: a servo's target angle, or a
    /// torque motor's torque ([`Drive`]).
    pub fn drive(&self, world: &mut World, action: &[f32]) {
        for (dof, a) in self.dofs.iter().zip(action) {
            if let Some(j) = world.impulse_joints.get_mut(dof.joint, false) {
                match self.motors {
                    Motors::Servo(servo) => {
                        j.data.set_motor_position(
                            dof.axis,
                            a * dof.range,
                            servo.stiffness,
                            servo.damping,
                        );
                    }
                    Motors::Torque(gear) => {
                        j.data
                            .set_motor_velocity(dof.axis, TORQUE_SPEED.copysign(*a), TORQUE_GAIN)
                            .set_motor_max_force(dof.axis, a.abs() * gear);
                    }
                }
            }
        }
    }

    /// Appends each actuated axis's angle: the twist of the child relative to the parent
    /// about the axis (0 in the stance).
    pub fn joint_angles(&self, world: &World, out: &mut Vec<f32>) {
        for dof in &self.dofs {
            let p = &world.bodies[dof.parent];
            let c = &world.bodies[dof.child];
            let mut rel = p.rotation().inverse() * *c.rotation();
            if rel.w < 0.0 {
                rel = -rel;
            }
            let twist =
                rel.x * dof.local_axis.x + rel.y * dof.local_axis.y + rel.z * dof.local_axis.z;
            out.push(2.0 * twist.atan2(rel.w));
        }
    }

    /// Appends each actuated axis's angular velocity: the child's relative to the parent's,
    /// about the axis.
    pub fn joint_velocities(&self, world: &World, out: &mut Vec<f32>) {
        for dof in &self.dofs {
            let p = &world.bodies[dof.parent];
            let c = &world.bodies[dof.child];
            let axis = *p.rotation() * dof.local_axis;
            out.push((c.angvel() - p.angvel()).dot(axis));
        }
    }

    /// The whole body's centre of mass, in world coordinates.
    pub fn center_of_mass(&self, world: &World) -> Vector {
        let (mut m, mut c) = (0.0, Vector::ZERO);
        for &h in &self.bodies {
            let b = &world.bodies[h];
            m += b.mass();
            c += b.center_of_mass() * b.mass();
        }
        c / m
    }
}
