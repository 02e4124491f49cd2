//! The rapier world every physics game runs in, and the helpers that build bodies in it.
//!
//! The world is z-up (gravity `-9.81 z`), like MuJoCo's. All agent bodies are built in their
//! rest pose: every body of an agent has the agent's heading as its rotation and its colliders
//! are shaped in place, so every joint reads angle 0 in the stance it is built in and a zero
//! action holds that stance.

use rapier3d::prelude::*;

use super::Shape;

/// Collision groups: an agent never collides with itself (its parts are in its own group and
/// its filter leaves that group out), and nothing tests pairs that cannot matter.
pub(crate) const GROUND: Group = Group::GROUP_1;
pub(crate) const BALL: Group = Group::GROUP_4;
pub(crate) const WALL: Group = Group::GROUP_5;

/// The group of player `p`'s body parts.
pub(crate) fn agent_group(p: usize) -> Group {
    if p == 0 {
        Group::GROUP_2
    } else {
        Group::GROUP_3
    }
}

/// Player `p`'s parts touch the ground, the ball, the walls and the other agent.
pub(crate) fn agent_groups(p: usize) -> InteractionGroups {
    InteractionGroups::new(
        agent_group(p),
        GROUND | BALL | WALL | agent_group(1 - p),
        InteractionTestMode::And,
    )
}

/// Everything in rapier's state, owned.
///
/// Not `Clone`: rapier's pipeline keeps solver caches between steps and a copy of the sets
/// with a fresh pipeline is not promised to continue bit for bit, so games clone by
/// replaying their episode instead.
pub(crate) struct World {
    pub gravity: Vector,
    pub params: IntegrationParameters,
    pub pipeline: PhysicsPipeline,
    pub islands: IslandManager,
    pub broad_phase: BroadPhaseBvh,
    pub narrow_phase: NarrowPhase,
    pub bodies: RigidBodySet,
    pub colliders: ColliderSet,
    pub impulse_joints: ImpulseJointSet,
    pub multibody_joints: MultibodyJointSet,
    pub soft_bodies: SoftBodySet,
    pub ccd: CCDSolver,
    /// What a viewer draws: every collider with its owner and shape.
    pub drawn: Vec<Drawn>,
}

/// One drawable collider.
#[derive(Clone, Debug)]
pub(crate) struct Drawn {
    pub collider: ColliderHandle,
    pub player: Option<usize>,
    pub shape: Shape,
    /// capsule: `[radius, half_length]` along its local z; ball: `[radius]`;
    /// box: half extents `[hx, hy, hz]`.
    pub size: Vec<f32>,
}

impl World {
    /// `solver_iterations` are rapier's substeps (TGS-soft); `pgs_iterations` are the
    /// constraint-solver passes in each substep (2 keep a humanoid's joint chain from sagging
    /// under its own weight; 1 lets it buckle at 4 substeps).
    pub fn new(dt: f32, solver_iterations: usize, pgs_iterations: usize) -> Self {
        let params = IntegrationParameters {
            dt,
            num_solver_iterations: solver_iterations,
            num_internal_pgs_iterations: pgs_iterations,
            ..IntegrationParameters::default()
        };
        World {
            gravity: Vector::new(0.0, 0.0, -9.81),
            params,
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::default(),
            narrow_phase: NarrowPhase::new(),
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            drawn: Vec::new(),
        }
    }

    pub fn step(&mut self) {
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// The quarantine is rapier's list of bodies it disabled because their state went
    /// non-finite.
    pub fn quarantined(&self) -> bool {
        !self.pipeline.quarantine().is_empty()
    }

    /// The player (0 or 1) whose body part collider `h` is, by its collision group.
    fn owner(&self, h: ColliderHandle) -> Option<usize> {
        let m = self.colliders.get(h)?.collision_groups().memberships;
        (0..2).find(|&p| m.contains(agent_group(p)))
    }

    /// Whether the two agents touched in the last step: a contact pair between a part of one
    /// and a part of the other that penetrates (a point at a negative distance, as
    /// gym-compete's `ct.dist < 0`) or that the solver pushed on during the step (a
    /// speculative contact that closed within the step, which no step boundary sees as
    /// penetrating).
    pub fn agents_touching(&self) -> bool {
        self.narrow_phase.contact_pairs().any(|pair| {
            let (Some(a), Some(b)) = (self.owner(pair.collider1), self.owner(pair.collider2))
            else {
                return false;
            };
            if a == b {
                return false;
            }
            let penetrating = match &pair.contacts {
                PairContacts::Rigid(r) => r
                    .manifolds
                    .iter()
                    .any(|m| m.points.iter().any(|p| p.dist < 0.0)),
                PairContacts::Soft { touching, .. } => *touching,
            };
            penetrating || pair.total_impulse_magnitude() > 0.0
        })
    }

    /// A fixed box whose top face is at height `top`.
    pub fn add_ground(&mut self, half_x: f32, half_y: f32, top: f32) {
        let body = self
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, top - 0.5)));
        let c = ColliderBuilder::cuboid(half_x, half_y, 0.5)
            .friction(1.0)
            .collision_groups(InteractionGroups::new(
                GROUND,
                Group::ALL,
                InteractionTestMode::And,
            ))
            .build();
        self.colliders.insert_with_parent(c, body, &mut self.bodies);
    }

    /// Attaches a collider to `body` and records it for drawing.
    pub fn attach(
        &mut self,
        body: RigidBodyHandle,
        collider: Collider,
        player: Option<usize>,
        shape: Shape,
        size: Vec<f32>,
    ) -> ColliderHandle {
        let h = self
            .colliders
            .insert_with_parent(collider, body, &mut self.bodies);
        self.drawn.push(Drawn {
            collider: h,
            player,
            shape,
            size,
        });
        h
    }
}

/// A capsule collider between two points given in its body's local frame.
pub(crate) fn capsule_between(a: Vector, b: Vector, radius: f32) -> (ColliderBuilder, Vec<f32>) {
    let d = b - a;
    let half = d.length() * 0.5;
    let rot = Rotation::from_rotation_arc(Vector::Z, d / d.length());
    let pose = Pose::from_parts((a + b) * 0.5, rot);
    (
        ColliderBuilder::capsule_z(half, radius).position(pose),
        vec![radius, half],
    )
}
