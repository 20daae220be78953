//! The rapier world of the free bodies' contact pass ([`crate::coupled`],
//! [`crate::coupled3`]), defined once for rapier2d-f64 and rapier3d-f64: the
//! two crates have the same API over different types, so [`contact_world`]
//! is a macro over the crate. What differs (the walls and bodies inserted,
//! how a pose and its change are read back) stays in each module.

/// Define `mod world` with `World` (the rapier sets, the pipeline and each
/// free body's rigid body and collider), `material` (the colliders'
/// contact material) and the world's `from_sets`, `step` and `touched`, over the
/// rapier crate `$rapier`.
macro_rules! contact_world {
    ($rapier:ident) => {
        mod world {
            use $rapier::prelude::*;

            /// The rapier world of the contact pass.
            pub struct World {
                pipeline: PhysicsPipeline,
                params: IntegrationParameters,
                islands: IslandManager,
                broad: DefaultBroadPhase,
                narrow: NarrowPhase,
                /// The rigid bodies (fixed walls have none: they are colliders).
                pub(super) bodies: RigidBodySet,
                colliders: ColliderSet,
                ij: ImpulseJointSet,
                mj: MultibodyJointSet,
                ccd: CCDSolver,
                /// Per slot: its rigid body and collider.
                pub(super) handles: Vec<(RigidBodyHandle, ColliderHandle)>,
            }

            impl std::fmt::Debug for World {
                fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                    f.debug_struct("Contact")
                        .field("bodies", &self.handles.len())
                        .field("colliders", &self.colliders.len())
                        .finish()
                }
            }

            /// No bounce (a body settling on the bottom of a tank); friction
            /// 0.5, a wet-contact value: contact here only keeps bodies apart.
            pub(super) fn material(b: ColliderBuilder) -> ColliderBuilder {
                b.restitution(0.0).friction(0.5).density(0.0)
            }

            impl World {
                /// The world of `bodies` and `colliders`, with rapier's
                /// tolerances (allowed penetration 1e-3, prediction 2e-3)
                /// scaled by `size`, the free bodies' size (m).
                pub(super) fn from_sets(
                    bodies: RigidBodySet,
                    colliders: ColliderSet,
                    handles: Vec<(RigidBodyHandle, ColliderHandle)>,
                    size: f64,
                ) -> Self {
                    let params = IntegrationParameters {
                        length_unit: size.max(1e-9),
                        ..IntegrationParameters::default()
                    };
                    World {
                        pipeline: PhysicsPipeline::new(),
                        params,
                        islands: IslandManager::new(),
                        broad: DefaultBroadPhase::new(),
                        narrow: NarrowPhase::new(),
                        bodies,
                        colliders,
                        ij: ImpulseJointSet::new(),
                        mj: MultibodyJointSet::new(),
                        ccd: CCDSolver::new(),
                        handles,
                    }
                }

                /// One rapier step of `dt` without gravity.
                pub(super) fn step(&mut self, dt: f64) {
                    self.params.dt = dt;
                    self.pipeline.step(
                        &Vector::zeros(),
                        &self.params,
                        &mut self.islands,
                        &mut self.broad,
                        &mut self.narrow,
                        &mut self.bodies,
                        &mut self.colliders,
                        &mut self.ij,
                        &mut self.mj,
                        &mut self.ccd,
                        None,
                        &(),
                        &(),
                    );
                }

                /// True when collider `ch` took a contact impulse in the last
                /// step.
                pub(super) fn touched(&self, ch: ColliderHandle) -> bool {
                    self.narrow
                        .contact_pairs_with(ch)
                        .any(|p| p.total_impulse_magnitude() > 0.0)
                }
            }
        }
    };
}

pub(crate) use contact_world;

/// The longest side of the scene's domain (m, at least 1e-9): the thickness
/// of the slabs that stand for a container's walls in the contact world.
pub(crate) fn domain_span(scene: &crate::scene::Scene) -> f64 {
    let (lo, hi) = (&scene.domain.min, &scene.domain.max);
    lo.iter()
        .zip(hi)
        .map(|(a, b)| b - a)
        .fold(0.0f64, f64::max)
        .max(1e-9)
}
