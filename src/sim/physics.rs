//! The rapier2d world of a scenario: robot bodies with their real footprints, obstacles,
//! elevator-zone sensors, floors as collision groups, and contact / clearance collection.
//!
//! Every robot is a kinematic position-based body whose collider is its footprint (a ball,
//! or a cuboid offset along the heading so that the body origin is the state's reference
//! point, SPEC §6.1). Obstacles are fixed balls, elevator zones fixed sensor cuboids, moving
//! obstacles kinematic balls in the group of their floor's level.
//!
//! **Floors.** A robot's floor is its z. The known floor levels are every robot's start
//! height, goal height and elevator top; each level owns one collision-group bit, and the
//! obstacles whose sphere cuts that level are balls of the cut radius in that level's
//! group. A robot between levels (riding an elevator) gets a *transit* bit shared only with
//! robots at the same height (within [`SAME_FLOOR_EPS`], as in planning); transit robots
//! see no obstacles (obstacles stand on floors). Groups are reassigned every control step.
//!
//! Contacts come from rapier's narrow phase (the contact graph after each step), never from
//! the planner's collision functions. Minimum clearances are parry distance queries on the
//! same collider shapes, culled by bounding circles.

use std::collections::HashMap;

use rapier2d::parry::query;
use rapier2d::prelude::*;

use crate::geometry::Footprint;
use crate::math::{Pose as PlanPose, Real, SAME_FLOOR_EPS};
use crate::world::Scenario;

/// Group bits reserved for floor levels; the rest are transit bits.
const LEVEL_BITS: usize = 24;
/// Penetration below this (m) is rapier's numerical contact noise, not a contact.
pub const CONTACT_TOLERANCE: Real = 1e-4;

/// What a collider stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Thing {
    /// Robot by index.
    Robot(usize),
    /// Obstacle by index in the scenario.
    Obstacle(usize),
    /// Elevator zone by index.
    Zone(usize),
    /// Moving obstacle by index in the scenario.
    Moving(usize),
}

/// The floor levels of a scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Floors {
    /// Known floor heights, ascending.
    pub levels: Vec<Real>,
}

impl Floors {
    /// Every robot's start height, goal height (3-D goals) and elevator top.
    pub fn from_scenario(sc: &Scenario) -> Self {
        let mut levels: Vec<Real> = Vec::new();
        let mut add = |z: Real| {
            if !levels.iter().any(|l| (l - z).abs() < SAME_FLOOR_EPS) {
                levels.push(z);
            }
        };
        for r in &sc.robots {
            add(r.dynamics.pose(&r.start, r.floor).z);
            if let (Some(g), true) = (r.goal, r.goal_has_floor) {
                add(g[2]);
            }
            if let crate::dynamics::Dynamics::ElevatorBicycle { top, .. } = r.dynamics {
                add(top);
            }
        }
        levels.sort_by(|a, b| a.total_cmp(b));
        levels.truncate(LEVEL_BITS);
        Floors { levels }
    }

    /// Index of the level at height `z`, if `z` is on one.
    pub fn level_of(&self, z: Real) -> Option<usize> {
        self.levels
            .iter()
            .position(|l| (l - z).abs() < SAME_FLOOR_EPS)
    }
}

fn bit(i: usize) -> Group {
    Group::from_bits_truncate(1u32 << i)
}

/// One robot's body in the physics world.
#[derive(Clone, Copy, Debug)]
pub struct RobotBody {
    /// The kinematic body (origin = the state's reference point).
    pub body: RigidBodyHandle,
    /// Its footprint collider.
    pub collider: ColliderHandle,
    /// Radius of the footprint's bounding disc.
    pub bound: Real,
    /// Offset of the footprint centre ahead of the reference point.
    pub offset: Real,
}

/// A contact (or intersection) seen by rapier in one physics step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepContact {
    /// The two things, ordered (robot first; lower index first).
    pub pair: (Thing, Thing),
    /// Penetration depth (m), positive.
    pub depth: Real,
    /// World point of the deepest contact.
    pub point: [Real; 2],
}

/// The rapier world of a scenario.
pub struct PhysicsScene {
    /// The rapier world (zero gravity; `integration_parameters.dt` is the substep).
    pub world: PhysicsWorld,
    /// Robot bodies by robot index.
    pub robots: Vec<RobotBody>,
    /// Floor levels.
    pub floors: Floors,
    /// Obstacle colliders: (handle, obstacle index, level index).
    pub obstacle_colliders: Vec<(ColliderHandle, usize, usize)>,
    /// Elevator-zone sensors by zone index.
    pub zone_sensors: Vec<ColliderHandle>,
    /// Moving obstacles (kinematic balls in their floor's group) by index:
    /// (body, collider).
    pub moving: Vec<(RigidBodyHandle, ColliderHandle)>,
    owner: HashMap<ColliderHandle, Thing>,
    /// Current group bit of every robot (None: sees nothing).
    groups: Vec<Option<usize>>,
    /// Robot control steps spent with no free group bit for a transit height (then the
    /// robot meets nothing; counted so that reports can say so).
    pub ungrouped: usize,
}

impl std::fmt::Debug for PhysicsScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhysicsScene")
            .field("robots", &self.robots.len())
            .field("floors", &self.floors)
            .field("obstacle_colliders", &self.obstacle_colliders.len())
            .finish()
    }
}

fn rapier_pose(p: &PlanPose) -> Pose {
    Pose::new(Vector::new(p.x, p.y), p.theta)
}

impl PhysicsScene {
    /// Build the world for `sc` with robots at `poses` (one per robot) and physics step
    /// `substep_dt` (s).
    pub fn new(sc: &Scenario, poses: &[PlanPose], substep_dt: Real) -> Self {
        let mut world = PhysicsWorld {
            gravity: Vector::ZERO,
            ..Default::default()
        };
        world.integration_parameters.dt = substep_dt;
        let floors = Floors::from_scenario(sc);
        let mut owner = HashMap::new();
        let mut robots = Vec::with_capacity(sc.robots.len());
        for (k, (r, p)) in sc.robots.iter().zip(poses).enumerate() {
            let (shape, offset) = match r.footprint {
                Footprint::Circle { radius } => (ColliderBuilder::ball(radius), 0.0),
                Footprint::Rect {
                    length,
                    width,
                    rear,
                    ..
                } => {
                    let off = (0.5 - rear) * length;
                    (
                        ColliderBuilder::cuboid(0.5 * length, 0.5 * width)
                            .translation(Vector::new(off, 0.0)),
                        off,
                    )
                }
            };
            let col = shape
                .active_collision_types(ActiveCollisionTypes::all())
                .active_events(ActiveEvents::COLLISION_EVENTS)
                .collision_groups(InteractionGroups::none());
            let (body, collider) = world.insert(
                RigidBodyBuilder::kinematic_position_based()
                    .pose(rapier_pose(p))
                    .can_sleep(false),
                col,
            );
            owner.insert(collider, Thing::Robot(k));
            robots.push(RobotBody {
                body,
                collider,
                bound: r.footprint.bounding_radius(),
                offset,
            });
        }
        // Obstacles: one ball per level the sphere cuts, radius of the cut for the
        // tallest robot box on that level (exact for boxes of equal height).
        let mut obstacle_colliders = Vec::new();
        let heights: Vec<Real> = sc
            .robots
            .iter()
            .map(|r| match r.footprint {
                Footprint::Rect { height, .. } => height,
                Footprint::Circle { .. } => 0.0,
            })
            .collect();
        let hmax = heights.iter().copied().fold(0.0, Real::max);
        for (o, ob) in sc.obstacles.iter().enumerate() {
            for (li, &level) in floors.levels.iter().enumerate() {
                let qz = ob.z - level;
                let ez = (-qz).max(qz - hmax).max(0.0);
                let r2 = ob.radius * ob.radius - ez * ez;
                if r2 <= 0.0 {
                    continue;
                }
                let col = ColliderBuilder::ball(r2.sqrt())
                    .translation(Vector::new(ob.x, ob.y))
                    .active_collision_types(ActiveCollisionTypes::all())
                    .collision_groups(InteractionGroups::new(
                        bit(li),
                        bit(li),
                        InteractionTestMode::And,
                    ));
                let h = world.insert_collider(col, None);
                owner.insert(h, Thing::Obstacle(o));
                obstacle_colliders.push((h, o, li));
            }
        }
        let mut zone_sensors = Vec::new();
        for (z, zn) in sc.elevators.iter().enumerate() {
            let col =
                ColliderBuilder::cuboid(0.5 * (zn.x_max - zn.x_min), 0.5 * (zn.y_max - zn.y_min))
                    .translation(Vector::new(
                        0.5 * (zn.x_min + zn.x_max),
                        0.5 * (zn.y_min + zn.y_max),
                    ))
                    .sensor(true)
                    .active_collision_types(ActiveCollisionTypes::all())
                    .collision_groups(InteractionGroups::all());
            let h = world.insert_collider(col, None);
            owner.insert(h, Thing::Zone(z));
            zone_sensors.push(h);
        }
        let mut moving = Vec::new();
        for (i, m) in sc.moving_obstacles.iter().enumerate() {
            let g = floors.level_of(m.z).map_or(InteractionGroups::none(), |l| {
                InteractionGroups::new(bit(l), bit(l), InteractionTestMode::And)
            });
            let col = ColliderBuilder::ball(m.radius)
                .active_collision_types(ActiveCollisionTypes::all())
                .collision_groups(g);
            let [x, y] = m.position(0.0);
            let (body, collider) = world.insert(
                RigidBodyBuilder::kinematic_position_based()
                    .pose(Pose::new(Vector::new(x, y), 0.0))
                    .can_sleep(false),
                col,
            );
            owner.insert(collider, Thing::Moving(i));
            moving.push((body, collider));
        }
        let mut scene = PhysicsScene {
            world,
            robots,
            floors,
            obstacle_colliders,
            zone_sensors,
            moving,
            owner,
            groups: vec![None; sc.robots.len()],
            ungrouped: 0,
        };
        scene.assign_groups(poses);
        scene
    }

    /// Reassign every robot's collision group from its height (see the module docs).
    pub fn assign_groups(&mut self, poses: &[PlanPose]) {
        let mut transit: Vec<Real> = Vec::new();
        for (k, p) in poses.iter().enumerate() {
            let b = match self.floors.level_of(p.z) {
                Some(l) => Some(l),
                None => match transit
                    .iter()
                    .position(|z| (z - p.z).abs() < SAME_FLOOR_EPS)
                {
                    Some(i) => Some(LEVEL_BITS + i),
                    None if LEVEL_BITS + transit.len() < 32 => {
                        transit.push(p.z);
                        Some(LEVEL_BITS + transit.len() - 1)
                    }
                    None => None,
                },
            };
            if b.is_none() {
                self.ungrouped += 1;
            }
            self.groups[k] = b;
            let g = match b {
                // Zone sensors are in (and filter) every group, so every grouped robot
                // meets them; otherwise a robot meets only its own floor's bit.
                Some(i) => InteractionGroups::new(bit(i), bit(i), InteractionTestMode::And),
                None => InteractionGroups::none(),
            };
            let h = self.robots[k].collider;
            if self.world.colliders[h].collision_groups() != g {
                self.world.colliders[h].set_collision_groups(g);
            }
        }
    }

    /// Group bit of robot `k` now (None: it interacts with nothing).
    pub fn group_of(&self, k: usize) -> Option<usize> {
        self.groups[k]
    }

    /// Set every robot's kinematic target for the next physics step.
    pub fn set_targets(&mut self, poses: &[PlanPose]) {
        for (rb, p) in self.robots.iter().zip(poses) {
            self.world.bodies[rb.body].set_next_kinematic_position(rapier_pose(p));
        }
    }

    /// Set every moving obstacle's kinematic target (positions, one per moving obstacle)
    /// for the next physics step.
    pub fn set_moving_targets(&mut self, positions: &[[Real; 2]]) {
        for (&(body, _), p) in self.moving.iter().zip(positions) {
            self.world.bodies[body]
                .set_next_kinematic_position(Pose::new(Vector::new(p[0], p[1]), 0.0));
        }
    }

    /// One physics step.
    pub fn step(&mut self) {
        self.world.step();
    }

    /// What a collider stands for.
    pub fn owner(&self, h: ColliderHandle) -> Option<Thing> {
        self.owner.get(&h).copied()
    }

    /// Penetrating contacts in rapier's contact graph now (depth above
    /// [`CONTACT_TOLERANCE`]), robot–robot and robot–obstacle.
    pub fn contacts(&self) -> Vec<StepContact> {
        let mut out = Vec::new();
        for p in self.world.contact_pairs() {
            let (Some(a), Some(b)) = (self.owner(p.collider1), self.owner(p.collider2)) else {
                continue;
            };
            let Some((_, c)) = p.find_deepest_contact() else {
                continue;
            };
            if -c.dist <= CONTACT_TOLERANCE {
                continue;
            }
            let pos1 = self.world.colliders[p.collider1].position();
            let w = pos1.transform_point(c.local_p1);
            let pair = if a <= b { (a, b) } else { (b, a) };
            if matches!(pair.0, Thing::Robot(_)) && !matches!(pair.1, Thing::Zone(_)) {
                out.push(StepContact {
                    pair,
                    depth: -c.dist,
                    point: [w.x, w.y],
                });
            }
        }
        out.sort_by_key(|c| c.pair);
        out
    }

    /// Robots whose footprint intersects each elevator-zone sensor now: `(robot, zone)`.
    pub fn zone_overlaps(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for (h1, _, h2, _, hit) in self.world.intersection_pairs() {
            if !hit {
                continue;
            }
            match (self.owner(h1), self.owner(h2)) {
                (Some(Thing::Robot(r)), Some(Thing::Zone(z)))
                | (Some(Thing::Zone(z)), Some(Thing::Robot(r))) => out.push((r, z)),
                _ => {}
            }
        }
        out.sort_unstable();
        out
    }

    /// Exact distance between two colliders' shapes at their current positions (0 when
    /// they touch or overlap).
    pub fn distance(&self, a: ColliderHandle, b: ColliderHandle) -> Real {
        let ca = &self.world.colliders[a];
        let cb = &self.world.colliders[b];
        query::distance(ca.position(), ca.shape(), cb.position(), cb.shape())
            .map(|d| d.distance)
            .unwrap_or(Real::INFINITY)
    }

    /// Footprint centre of robot `k` now (for bounding-circle culling).
    pub fn centre(&self, k: usize) -> (Real, Real) {
        let rb = &self.robots[k];
        let p = self.world.bodies[rb.body].position();
        let c = p.transform_point(Vector::new(rb.offset, 0.0));
        (c.x, c.y)
    }
}
