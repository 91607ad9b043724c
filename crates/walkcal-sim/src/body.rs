//! The robot's body in rapier3d: an AIBO ERS-7-like quadruped of about 1.6 kg built as one
//! multibody (reduced coordinates) with a free trunk and three revolute joints per leg
//! (rotator, abductor, knee), each driven by a force-based position motor with a torque limit.
//!
//! World frame: z up, floor at z = 0. Only the trunk, the head and the feet have colliders;
//! they are in one collision group that meets only the floor's, so the robot never collides
//! with itself. No body may sleep (a sleeping robot ignores new motor targets).

use super::engine::{Geometry, Leg};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use walkcal_core::venue::surface::Surface;

/// Physics settings: the step rate and solver iterations decide accuracy and cost.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhysicsConfig {
    /// Physics steps per second of robot time.
    pub step_hz: f64,
    /// Constraint solver iterations per step.
    pub solver_iterations: usize,
    /// Motor stiffness, N m/rad.
    pub motor_kp: f64,
    /// Motor damping, N m s/rad.
    pub motor_kd: f64,
    /// Motor torque limit, N m.
    pub motor_torque_nm: f64,
    /// Servo speed limit, rad/s (ERS-7 class servos: about 0.1 s per 60 degrees).
    pub servo_speed_radps: f64,
    /// Keep the multibody mass matrix (and its factorization) of the start of a step for all
    /// its substeps, rather than recomputing it after each (rapier upstream). Much cheaper;
    /// the matrix lags the pose by at most one step (2.5 ms at 400 Hz). The reference settings
    /// recompute it.
    #[serde(default)]
    pub mass_matrix_per_step: bool,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            step_hz: 400.0,
            // What every preset needs (`Surface::substeps`, `walkcal bench accuracy`).
            solver_iterations: 10,
            motor_kp: 50.0,
            motor_kd: 0.5,
            motor_torque_nm: 1.6,
            servo_speed_radps: 7.0,
            mass_matrix_per_step: true,
        }
    }
}

impl PhysicsConfig {
    /// The reference settings every faster setting is checked against (1000 Hz, 16 iterations).
    pub fn reference() -> Self {
        Self {
            step_hz: 1000.0,
            solver_iterations: 16,
            mass_matrix_per_step: false,
            ..Self::default()
        }
    }

    /// The settings a surface is simulated at: the default step rate, with as many substeps
    /// as the surface needs to be within 2 % of its converged reference.
    pub fn for_surface(surface: &Surface) -> Self {
        Self {
            solver_iterations: surface.substeps(),
            ..Self::default()
        }
    }

    /// The converged reference of a surface (upstream rapier's algorithm at fine settings).
    pub fn reference_for(surface: &Surface) -> Self {
        let (step_hz, solver_iterations) = surface.reference_settings();
        Self {
            step_hz,
            solver_iterations,
            ..Self::reference()
        }
    }
}

/// Masses of the body parts, kg. They add up to about 1.6 kg.
const TRUNK_KG: f32 = 0.95;
const HEAD_KG: f32 = 0.15;
const HIP_KG: f32 = 0.02;
const THIGH_KG: f32 = 0.07;
const SHIN_KG: f32 = 0.04;
const FOOT_KG: f32 = 0.01;

/// Trunk half extents (180 x 100 x 60 mm).
const TRUNK_HALF: [f32; 3] = [0.09, 0.05, 0.03];

/// Handles of one leg.
#[derive(Debug, Clone, Copy)]
struct LegParts {
    joints: [MultibodyJointHandle; 3],
    shin: RigidBodyHandle,
    /// Shin length, knee to foot center, m.
    lower_m: f32,
}

/// A pose in the world, f64, for code outside the physics.
pub type Pose = Isometry3<f64>;

/// The simulated body and its physics world.
pub struct Body {
    world: PhysicsWorld,
    trunk: RigidBodyHandle,
    legs: [LegParts; 4],
    geometry: Geometry,
    config: PhysicsConfig,
    pile_m: f64,
    pile_drag: f64,
}

fn v3(x: f64, y: f64, z: f64) -> Vector {
    Vector::new(x as f32, y as f32, z as f32)
}

fn cuboid_inertia(m: f32, hx: f32, hy: f32, hz: f32) -> Vector {
    let (a, b, c) = (2.0 * hx, 2.0 * hy, 2.0 * hz);
    Vector::new(
        m / 12.0 * (b * b + c * c),
        m / 12.0 * (a * a + c * c),
        m / 12.0 * (a * a + b * b),
    )
}

impl Body {
    /// Builds the robot standing with straight legs, trunk at (x, y) with heading `yaw_rad`,
    /// feet just above the floor of `surface`. Each leg's thigh and shin are longer than
    /// `geometry` says by its `leg_offsets_m` (a robot variant; the walk engine does not know).
    pub fn new(
        surface: &Surface,
        geometry: Geometry,
        config: PhysicsConfig,
        leg_offsets_m: [(f64, f64); 4],
        (x_m, y_m, yaw_rad): (f64, f64, f64),
    ) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        let ip = &mut world.integration_parameters;
        ip.dt = (1.0 / config.step_hz) as f32;
        ip.num_solver_iterations = config.solver_iterations.max(1);
        ip.multibody_mass_matrix_per_step = config.mass_matrix_per_step;
        // Recycling keeps contact points of a pair that moved less than 5 cm: a rolling foot
        // would keep a stale contact point. Six colliders are cheap to update every step.
        ip.contact_recycling = false;
        let soft =
            SpringCoefficients::new(surface.contact_hz as f32, surface.contact_damping as f32);
        ip.contact_softness = soft;
        ip.static_contact_softness = soft;

        let robot_group =
            InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And);
        let floor_group =
            InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And);
        let mu = surface.friction as f32;

        // The floor: a large fixed slab with its top face at z = 0.
        let floor = world.bodies.insert(RigidBodyBuilder::fixed());
        world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(30.0, 30.0, 0.05)
                .translation(Vector::new(0.0, 0.0, -0.05))
                .friction(mu)
                .collision_groups(floor_group),
            floor,
            &mut world.bodies,
        );

        let longest = leg_offsets_m
            .iter()
            .map(|(a, b)| a + b)
            .fold(0.0_f64, f64::max);
        let stand_z = -geometry.hip_z_m
            + geometry.upper_m
            + geometry.lower_m
            + longest
            + geometry.foot_radius_m
            + 0.004;
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad);
        let base = Isometry3::from_parts(Translation3::new(x_m, y_m, stand_z), rot);
        let to_world = |p: [f64; 3]| {
            let w = base * nalgebra::Point3::new(p[0], p[1], p[2]);
            v3(w.x, w.y, w.z)
        };
        let quat = glam_quat(&rot);

        let trunk = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(Pose3::from_parts(to_world([0.0, 0.0, 0.0]), quat))
                .can_sleep(false),
        );
        world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(TRUNK_HALF[0], TRUNK_HALF[1], TRUNK_HALF[2])
                .mass(TRUNK_KG)
                .friction(mu)
                .collision_groups(robot_group),
            trunk,
            &mut world.bodies,
        );
        world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(0.035, 0.03, 0.03)
                .translation(Vector::new(0.115, 0.0, 0.055))
                .mass(HEAD_KG)
                .friction(mu)
                .collision_groups(robot_group),
            trunk,
            &mut world.bodies,
        );

        let motor = |axis: Vector, anchor: Vector| {
            RevoluteJointBuilder::new(axis)
                .local_anchor1(anchor)
                .local_anchor2(Vector::ZERO)
                .contacts_enabled(false)
                .motor_model(MotorModel::ForceBased)
                .motor_position(0.0, config.motor_kp as f32, config.motor_kd as f32)
                .motor_max_force(config.motor_torque_nm as f32)
        };

        let legs = Leg::ALL.map(|leg| {
            let (d1, d2) = leg_offsets_m[leg as usize];
            let (l1, l2) = (
                (geometry.upper_m + d1) as f32,
                (geometry.lower_m + d2) as f32,
            );
            let hip = geometry.hip(leg);
            let hip_w = to_world(hip);
            let knee_w = to_world([hip[0], hip[1], hip[2] - (geometry.upper_m + d1)]);
            let hip_body = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(Pose3::from_parts(hip_w, quat))
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        Vector::ZERO,
                        HIP_KG,
                        Vector::splat(HIP_KG * 0.01 * 0.01 * 0.4),
                    )),
            );
            let thigh = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(Pose3::from_parts(hip_w, quat))
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        Vector::new(0.0, 0.0, -l1 * 0.5),
                        THIGH_KG,
                        cuboid_inertia(THIGH_KG, 0.012, 0.012, l1 * 0.5),
                    )),
            );
            let shin = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(Pose3::from_parts(knee_w, quat))
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        Vector::new(0.0, 0.0, -l2 * 0.5),
                        SHIN_KG,
                        cuboid_inertia(SHIN_KG, 0.01, 0.01, l2 * 0.5),
                    )),
            );
            world.colliders.insert_with_parent(
                ColliderBuilder::ball(geometry.foot_radius_m as f32)
                    .translation(Vector::new(0.0, 0.0, -l2))
                    .mass(FOOT_KG)
                    .friction(mu)
                    .collision_groups(robot_group),
                shin,
                &mut world.bodies,
            );
            let hip_anchor = v3(hip[0], hip[1], hip[2]);
            let j1 = world
                .multibody_joints
                .insert(trunk, hip_body, motor(Vector::Y, hip_anchor), true)
                .expect("rotator joint forms a tree");
            let j2 = world
                .multibody_joints
                .insert(hip_body, thigh, motor(Vector::X, Vector::ZERO), true)
                .expect("abductor joint forms a tree");
            let j3 = world
                .multibody_joints
                .insert(
                    thigh,
                    shin,
                    motor(Vector::Y, Vector::new(0.0, 0.0, -l1)),
                    true,
                )
                .expect("knee joint forms a tree");
            LegParts {
                joints: [j1, j2, j3],
                shin,
                lower_m: l2,
            }
        });

        Self {
            world,
            trunk,
            legs,
            geometry,
            config,
            pile_m: surface.pile_mm / 1000.0,
            pile_drag: surface.pile_drag_ns_per_m,
        }
    }

    /// The physics settings in use.
    pub fn config(&self) -> &PhysicsConfig {
        &self.config
    }

    /// Physics step length, s.
    pub fn dt_s(&self) -> f64 {
        1.0 / self.config.step_hz
    }

    /// Sets the motor targets (rotator, abductor, knee) of each leg: angles, rad, and their
    /// rates, rad/s (the velocity feed-forward keeps the damping from lagging the trajectory),
    /// and each motor's torque limit for this step, N m.
    pub(crate) fn set_joint_targets(
        &mut self,
        q: &[[f64; 3]; 4],
        qdot: &[[f64; 3]; 4],
        torque_nm: &[[f64; 3]; 4],
    ) {
        let (kp, kd) = (self.config.motor_kp as f32, self.config.motor_kd as f32);
        for (l, leg) in self.legs.iter().enumerate() {
            for (k, j) in leg.joints.iter().enumerate() {
                if let Some((mb, link_id)) = self.world.multibody_joints.get_mut(*j)
                    && let Some(link) = mb.link_mut(link_id)
                {
                    link.joint
                        .data
                        .set_motor(JointAxis::AngX, q[l][k] as f32, qdot[l][k] as f32, kp, kd)
                        .set_motor_max_force(JointAxis::AngX, torque_nm[l][k] as f32);
                }
            }
        }
    }

    /// Advances the physics by one step, with the pile drag of the surface on each foot.
    pub fn step(&mut self) {
        if self.pile_m > 0.0 && self.pile_drag > 0.0 {
            let r = self.geometry.foot_radius_m;
            for leg in &self.legs {
                let l2 = leg.lower_m;
                let rb = &mut self.world.bodies[leg.shin];
                rb.reset_forces(false);
                rb.reset_torques(false);
                let foot = rb.position().transform_point(Vector::new(0.0, 0.0, -l2));
                let clearance = foot.z as f64 - r;
                if clearance < self.pile_m {
                    let depth = ((self.pile_m - clearance) / self.pile_m).min(1.5);
                    let v = rb.velocity_at_point(foot);
                    let c = (self.pile_drag * depth) as f32;
                    let f = Vector::new(-c * v.x, -c * v.y, 0.0);
                    rb.add_force_at_point(f, foot, false);
                }
            }
        }
        self.world.step();
    }

    /// The trunk pose in the world (f64).
    pub(crate) fn trunk_pose(&self) -> Pose {
        to_iso(self.world.bodies[self.trunk].position())
    }

    /// Foot center positions in the world, m, in [`Leg::ALL`] order.
    pub fn feet(&self) -> [[f64; 3]; 4] {
        self.legs.map(|leg| {
            let p = self.world.bodies[leg.shin]
                .position()
                .transform_point(Vector::new(0.0, 0.0, -leg.lower_m));
            [p.x as f64, p.y as f64, p.z as f64]
        })
    }

    /// Current joint angles (rotator, abductor, knee) per leg, rad, read from the bodies.
    pub(crate) fn joint_angles(&self) -> [[f64; 3]; 4] {
        self.legs.map(|leg| {
            let mut q = [0.0; 3];
            for (k, j) in leg.joints.iter().enumerate() {
                if let Some((mb, link_id)) = self.world.multibody_joints.get(*j)
                    && let Some(link) = mb.link(link_id)
                {
                    q[k] = link.joint.coords()[3] as f64;
                }
            }
            q
        })
    }
}

fn glam_quat(q: &UnitQuaternion<f64>) -> Rotation {
    Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize()
}

fn to_iso(p: &Pose3) -> Pose {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(
            r.w as f64, r.x as f64, r.y as f64, r.z as f64,
        )),
    )
}
