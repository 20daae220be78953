//! Scene files: typed TOML naming the geometry, fluid, resolution, integrator,
//! output interval and the list of effects. Unknown keys are errors; every error
//! names the file, the key and what was expected.
//!
//! Units are SI throughout (m, s, kg); 2D densities are per unit depth.

use serde::Deserialize;
use sph_core::flows::AnalyticFlow;
use std::path::{Path, PathBuf};

/// A whole scene.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Human-readable name (used in output file names and metadata).
    pub name: String,
    /// `"sph"` (default): the δ-SPH solver; `"kinematic"`: particles advected by
    /// an analytic velocity field, no SPH dynamics.
    #[serde(default)]
    pub kind: SceneKind,
    /// Spatial dimension, 2 or 3.
    pub dim: usize,
    /// The simulation domain (bounding box, periodic axes).
    pub domain: Domain,
    /// Particle spacing and kernel size.
    pub resolution: Resolution,
    /// End time, output interval, integrator.
    pub time: TimeControl,
    /// Fluid properties (required for `kind = "sph"`).
    #[serde(default)]
    pub fluid: Option<Fluid>,
    /// Regions filled with fluid particles at t = 0.
    #[serde(default, rename = "fluid-block")]
    pub fluid_blocks: Vec<FluidBlock>,
    /// Solid walls and bodies, modelled by fixed ghost particles.
    #[serde(default, rename = "solid")]
    pub solids: Vec<Solid>,
    /// The effects assembled into the step pipeline; absent effects cost nothing.
    #[serde(default)]
    pub effects: Effects,
    /// The analytic flow of a kinematic scene.
    #[serde(default)]
    pub flow: Option<AnalyticFlow>,
    /// FTLE windows in seconds ([`crate::ftle`]).
    #[serde(default)]
    pub ftle: crate::ftle::FtleWindows,
    /// Inflow and outflow buffers with particle recycling (eq. 19).
    #[serde(default, rename = "open-boundary")]
    pub open_boundary: Option<crate::open_boundary::OpenBoundary>,
    /// Particle splitting region (paper §IV.C, Fig. 5).
    #[serde(default)]
    pub splitting: Option<crate::splitting::Splitting>,
    /// Probes: time series sampled during the run ([`crate::probes`]).
    #[serde(default, rename = "probe")]
    pub probes: Vec<crate::probes::Probe>,
}

/// What the scene simulates.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum SceneKind {
    /// Weakly-compressible δ-SPH.
    #[default]
    Sph,
    /// Particles advected by `flow` with RK4.
    Kinematic,
}

/// Domain box and periodicity.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Lower corner (m); `dim` entries.
    pub min: Vec<f64>,
    /// Upper corner (m); `dim` entries.
    pub max: Vec<f64>,
    /// Per axis: wrap particles periodically between `min` and `max`.
    #[serde(default)]
    pub periodic: Vec<bool>,
}

/// Resolution.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resolution {
    /// Initial particle spacing Δx (m).
    pub dx: f64,
    /// Smoothing length ratio h/Δx; the Wendland C2 support is 2h. Default 2
    /// (≈50 neighbours in 2D, the paper's choice); 1.3 is the usual cheaper value.
    #[serde(default = "default_h_over_dx")]
    pub h_over_dx: f64,
}

fn default_h_over_dx() -> f64 {
    2.0
}

/// Time control.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeControl {
    /// End time (s).
    pub end: f64,
    /// Interval between output frames (s).
    pub output_interval: f64,
    /// Time integrator.
    #[serde(default)]
    pub integrator: Integrator,
    /// Acoustic Courant number: Δt ≤ cfl · h / (c0 + max|u|). Default 1.0 for
    /// RK4, 0.5 for the symplectic scheme and the dual scheme's acoustic
    /// sub-steps.
    #[serde(default)]
    pub cfl: Option<f64>,
    /// Fixed time step for kinematic scenes (s); SPH scenes adapt Δt.
    #[serde(default)]
    pub dt: Option<f64>,
    /// Dual time stepping only: where the acoustic sub-steps take each
    /// pair's x_ij and kernel gradient (see [`PairGeometry`]).
    #[serde(default)]
    pub pair_geometry: PairGeometry,
}

/// Where dual time stepping's acoustic sub-steps take the pairs' geometry
/// (`[time] pair_geometry`). The pair list (who neighbours whom) is built
/// once per advection step either way.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PairGeometry {
    /// x_ij and ∇W frozen at the advection step's start, as SPHinXsys does
    /// (the fastest). Under strong compression the density drifts below the
    /// particle arrangement: the error δt Σ u_ijᵀ ∇∇W u_ij of the frozen
    /// gradient is quadratic in the relative velocity, so it does not cancel
    /// (a periodic water hammer at ±0.1 c0: −8.0% mean density by t = 3 s).
    #[default]
    Frozen,
    /// x_ij and ∇W at each sub-step's positions (the momentum pass at its
    /// midpoint, the continuity pass at its end), as the single-step
    /// schemes take them: no drift (the same water hammer: +0.20%, RK4
    /// +0.09%), for one square root and kernel factor per pair and pass.
    Moving,
}

/// Time integrator.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Classical 4th-order Runge–Kutta (four evaluations per step), as in the
    /// δ-SPH papers.
    #[default]
    Rk4,
    /// 2nd-order symplectic position-Verlet predictor–corrector (two
    /// evaluations per step).
    Symplectic,
    /// Dual time stepping (as SPHinXsys does): an advection step of
    /// Δt = 0.25 h / max(max|u|, U) (also bounded by the viscous and
    /// body-force limits) rebuilds the neighbour pairs with their kernel
    /// gradients, renormalises, fits the ghosts' MLS weights, detects the free
    /// surface and shifts once; inside it, acoustic sub-steps of
    /// Δt ≤ cfl · h / (c0 + max|u|) (default cfl 0.5) update density,
    /// pressure, velocity and position over the frozen pairs (or moving
    /// ones: [`TimeControl::pair_geometry`]). Only for scenes
    /// without moving or free bodies, open boundaries, splitting or wall
    /// friction (validation refuses the others).
    Dual,
}

/// Fluid properties.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fluid {
    /// Reference density ρ0 (kg/m^D).
    pub rho0: f64,
    /// Artificial sound speed c0 (m/s). Give `c0` or `reference_velocity`.
    #[serde(default)]
    pub c0: Option<f64>,
    /// Reference velocity U (m/s); c0 = 10 U (Mach 0.1).
    #[serde(default)]
    pub reference_velocity: Option<f64>,
}

/// A region filled with fluid on a Cartesian lattice of spacing Δx.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    /// Lower corner (m).
    pub min: Vec<f64>,
    /// Upper corner (m).
    pub max: Vec<f64>,
    /// Initial velocity field.
    #[serde(default)]
    pub velocity: InitialVelocity,
    /// Initial pressure field.
    #[serde(default)]
    pub pressure: InitialPressure,
}

/// Initial velocity of a fluid block.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum InitialVelocity {
    /// At rest.
    #[default]
    Rest,
    /// Uniform velocity (m/s).
    Uniform {
        /// Velocity vector.
        value: Vec<f64>,
    },
    /// 2D Taylor–Green vortex on the unit-periodic box of side `length`:
    /// u = −U cos(2πx/L) sin(2πy/L), v = U sin(2πx/L) cos(2πy/L).
    TaylorGreen {
        /// Velocity amplitude U (m/s).
        u: f64,
        /// Box side L (m).
        length: f64,
    },
}

/// Initial pressure of a fluid block.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InitialPressure {
    /// p = 0 (ρ = ρ0).
    #[default]
    Zero,
    /// Hydrostatic under the scene's gravity, free surface at the block's top.
    Hydrostatic,
    /// The Taylor–Green pressure p = −¼ρU²(cos 4πx/L + cos 4πy/L).
    TaylorGreen,
    /// A uniform pressure p (Pa), `pressure = { uniform = 10.0 }`: in a closed
    /// box it stays as a background pressure (the fluid's mass and volume are
    /// fixed), which keeps the pressure behind a towed body positive (no
    /// tensile instability in its wake).
    Uniform(f64),
}

/// A solid: the region it occupies is filled with fixed ghost particles down to
/// the kernel support depth (Marrone et al. 2011).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Solid {
    /// Geometry.
    pub shape: Shape,
    /// Wall condition for the velocity.
    #[serde(default)]
    pub wall: WallCondition,
    /// Prescribed rigid motion of a body (`[solid.motion]`); absent: fixed.
    #[serde(default)]
    pub motion: Option<crate::motion::Motion>,
    /// Reference values of the drag and lift coefficients (`[solid.coefficients]`).
    #[serde(default)]
    pub coefficients: Option<ForceCoefficients>,
}

/// Reference values for Cd = F·e / (½ ρ0 U² L^(D−1)) and Cl = F·(ẑ × e) / (…).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ForceCoefficients {
    /// Reference speed U (m/s).
    pub speed: f64,
    /// Reference length L (m): the diameter or chord (2D); L² is the area in 3D.
    pub length: f64,
    /// Direction e of the oncoming flow relative to the body (`dim` entries;
    /// a body towed along +x sees the flow along −x).
    pub flow_direction: Vec<f64>,
}

/// Solid shapes. Containers hold the fluid inside; bodies are closed shapes
/// placed in the flow (the solid is the inside).
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Shape {
    /// Box container: the solid is everything outside `[min, max]`.
    Container {
        /// Lower corner (m).
        min: Vec<f64>,
        /// Upper corner (m).
        max: Vec<f64>,
    },
    /// Half-space: the solid is on the side opposite to `normal`.
    Plane {
        /// A point of the wall (m).
        point: Vec<f64>,
        /// Normal pointing into the fluid.
        normal: Vec<f64>,
    },
    /// Circle (2D) or sphere (3D) body.
    Circle {
        /// Centre (m).
        center: Vec<f64>,
        /// Radius (m).
        radius: f64,
    },
    /// Axis-aligned rectangle / box body.
    Rectangle {
        /// Lower corner (m).
        min: Vec<f64>,
        /// Upper corner (m).
        max: Vec<f64>,
    },
    /// 2D ellipse body.
    Ellipse {
        /// Centre (m).
        center: [f64; 2],
        /// Semi-axes (a, b) (m).
        semi_axes: [f64; 2],
        /// Rotation of the a-axis from x, degrees counter-clockwise.
        #[serde(default)]
        angle_deg: f64,
    },
    /// 2D simple polygon body (vertices in order, either orientation).
    Polygon {
        /// Vertices (m).
        vertices: Vec<[f64; 2]>,
    },
    /// 3D body bounded by a closed triangle mesh read from an STL file
    /// (ASCII or binary; [`crate::mesh`] checks that it is closed,
    /// consistently and outward oriented and non-degenerate).
    Mesh {
        /// The STL file: absolute, or relative to the scene file's directory.
        file: PathBuf,
        /// Translation added to the mesh's coordinates (m); default none.
        #[serde(default)]
        offset: [f64; 3],
        /// The checked mesh, read by [`Scene::parse`] (not a scene key).
        #[serde(skip)]
        mesh: Option<std::sync::Arc<crate::mesh::TriangleMesh>>,
    },
    /// 3D simplified ship hull ([`crate::hull`], the paper's Fig. 11): a
    /// prism with a wedge bow and a sharp bilge, its transom at `origin`'s x,
    /// its keel at `origin`'s z, its centre plane at `origin`'s y, its stem
    /// at x = origin + length.
    Hull {
        /// Length L, transom to stem (m).
        length: f64,
        /// Beam B (m).
        beam: f64,
        /// Keel to deck (m).
        height: f64,
        /// Length of the wedge bow (m).
        bow_length: f64,
        /// The keel point of the transom on the centre plane (m).
        origin: [f64; 3],
    },
}

impl Shape {
    /// The analytic hull of a [`Shape::Hull`] and its origin.
    pub fn hull(&self) -> Option<(crate::hull::Hull, [f64; 3])> {
        match self {
            Shape::Hull {
                length,
                beam,
                height,
                bow_length,
                origin,
            } => Some((
                crate::hull::Hull {
                    length: *length,
                    beam: *beam,
                    height: *height,
                    bow_length: *bow_length,
                },
                *origin,
            )),
            _ => None,
        }
    }
}

/// Velocity condition at a wall.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum WallCondition {
    /// Tangential velocity mirrored, normal velocity reversed.
    #[default]
    FreeSlip,
    /// Ghost velocity reversed (zero velocity at the wall).
    NoSlip,
}

/// The effects a scene may name. Each present table is one stage (or one term
/// compiled into the interaction pass); absent ones are not in the pipeline.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct Effects {
    /// Body force.
    pub gravity: Option<Gravity>,
    /// Laminar viscosity.
    pub viscosity: Option<Viscosity>,
    /// Monaghan artificial viscosity.
    pub artificial_viscosity: Option<ArtificialViscosity>,
    /// δ-SPH density diffusion.
    pub density_diffusion: Option<DensityDiffusion>,
    /// Lind et al. (2012) particle shifting.
    pub shifting: Option<Shifting>,
    /// Marrone et al. (2010) free-surface detection.
    pub free_surface: Option<FreeSurface>,
    /// Turbulent wall friction by the log law of the wall (a wall function on
    /// the first particle layer; for free-slip ghost walls).
    pub wall_friction: Option<WallFriction>,
    /// δ⁺-SPH's tensile instability control (Sun et al. 2017).
    pub tensile_control: Option<TensileControl>,
}

/// Tensile instability control (TIC) of the δ⁺-SPH model (Sun, Colagrossi,
/// Marrone & Zhang 2017, CPC 215): a particle i at negative pressure away
/// from a free surface takes the pair pressure p_j − p_i in the momentum
/// equation instead of p_j + p_i. A uniform pressure then pushes nothing, of
/// either sign, and a negative one does not pull particles into clumps, so a
/// wake's suction can be run without a background pressure (which biases a
/// body's force through the kernel sum's imbalance at the wall). The price
/// is exact momentum conservation where it acts. Particles flagged on the
/// free surface, or with λ < 0.9 (the near-surface band shifting also
/// treats apart), keep p_j + p_i.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TensileControl {}

/// Wall shear stress from the smooth-wall law of the wall, applied to the
/// fluid particles within Δx of a solid surface: the friction velocity u* of
/// the particle's tangential velocity u_t at y = Δx/2 solves
/// u_t/u* = ln(y u*/ν)/κ + B (y⁺ ≥ 11.06; below it the viscous sublayer
/// u_t/u* = y⁺), and the particle decelerates by u*²/Δx along u_t (the wall
/// stress on a layer Δx thick). Use with free-slip walls: the ghosts then
/// carry no shear of their own.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallFriction {
    /// Kinematic viscosity of the real fluid ν (m²/s), e.g. 1.0e-6 for water
    /// at 20 °C (the wall law needs the physical value even when the bulk is
    /// run inviscid).
    pub nu: f64,
    /// von Kármán constant κ (default 0.41).
    #[serde(default = "default_kappa")]
    pub kappa: f64,
    /// Log-law intercept B for a smooth wall (default 5.2).
    #[serde(default = "default_log_b")]
    pub b: f64,
}

fn default_kappa() -> f64 {
    0.41
}
fn default_log_b() -> f64 {
    5.2
}

/// Gravity.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gravity {
    /// Acceleration vector (m/s²), `dim` entries.
    pub g: Vec<f64>,
}

/// Laminar viscosity (Morris, Fox & Zhu 1997 operator).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Viscosity {
    /// Kinematic viscosity ν (m²/s). Give `nu` or `reynolds` with `length`.
    #[serde(default)]
    pub nu: Option<f64>,
    /// Reynolds number Re = U L / ν (U: the fluid's reference velocity).
    #[serde(default)]
    pub reynolds: Option<f64>,
    /// Reference length L for `reynolds` (m).
    #[serde(default)]
    pub length: Option<f64>,
}

/// Artificial viscosity α (Monaghan), ν_art = α h c0 / (2(D+2)).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArtificialViscosity {
    /// α (dimensionless), typically 0.01–0.1.
    pub alpha: f64,
}

/// δ-SPH density diffusion (Antuono et al. 2010) with renormalised gradients.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DensityDiffusion {
    /// δ (dimensionless), default 0.1.
    #[serde(default = "default_delta")]
    pub delta: f64,
}

fn default_delta() -> f64 {
    0.1
}

/// Particle shifting (Lind et al. 2012) with the free-surface correction.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shifting {
    /// Shifting coefficient A in δr = −A h U Δt ∇C (U: reference velocity;
    /// A = 4 matches the δ⁺-SPH law δr = −CFL·Ma·(2h)²∇C).
    #[serde(default = "default_shift_a")]
    pub coefficient: f64,
    /// Carry density and velocity with the shift to first order,
    /// φ_i ← φ_i + δr_i · ∇φ_i with the renormalised SPH gradient (Xu et al.
    /// 2009; Lind et al. 2012). Off by default: the shift then moves a
    /// particle without changing its state, an O(|δr| |∇φ|) error where the
    /// gradients are steep (an impact).
    #[serde(default)]
    pub taylor_correction: bool,
    /// What the shift does within one kernel support (2h) of a solid wall
    /// or body: `"full"` (the default, as in the bulk), `"tangential"` (the
    /// component along the wall's normal is removed, as at the free
    /// surface) or `"none"` (no shift).
    #[serde(default)]
    pub near_walls: NearWalls,
}

/// [`Shifting::near_walls`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NearWalls {
    /// Shift as in the bulk.
    #[default]
    Full,
    /// Shift only along the wall.
    Tangential,
    /// Do not shift.
    None,
}

impl Default for Shifting {
    fn default() -> Self {
        Self {
            coefficient: default_shift_a(),
            taylor_correction: false,
            near_walls: NearWalls::Full,
        }
    }
}

fn default_shift_a() -> f64 {
    4.0
}

/// Free-surface detection (Marrone et al. 2010).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FreeSurface {
    /// Below this smallest eigenvalue of the renormalisation matrix a particle is
    /// on the free surface outright (Marrone: 0.2).
    #[serde(default = "default_fs_low")]
    pub lambda_surface: f64,
    /// Above this it is interior (Marrone: 0.75); in between the scan-region test
    /// decides.
    #[serde(default = "default_fs_high")]
    pub lambda_interior: f64,
}

fn default_fs_low() -> f64 {
    0.2
}
fn default_fs_high() -> f64 {
    0.75
}

/// A scene that could not be loaded: names the file, the key and what was expected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneLoadError {
    /// The file could not be read.
    #[error("{path}: cannot read scene file: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// TOML syntax or type error (serde names the key).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message, naming the key and the expected type.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{path}: `{key}`: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The offending key, as a dotted path.
        key: String,
        /// What was expected.
        message: String,
    },
    /// The path is not a file that can hold a scene (a device, directory, socket).
    #[error("{path}: expected a scene file (TOML text), found {kind}")]
    NotAFile {
        /// The path.
        path: PathBuf,
        /// What it is instead.
        kind: &'static str,
    },
    /// A mesh body's STL file could not be read or is not a closed,
    /// consistently oriented surface.
    #[error("{path}: `{key}`: {source}")]
    Mesh {
        /// The scene file.
        path: PathBuf,
        /// The key naming the mesh file (`solid[i].shape.file`).
        key: String,
        /// What is wrong with the mesh (it names the mesh file).
        source: Box<crate::mesh::MeshLoadError>,
    },
    /// The file is larger than the scene-file limit.
    #[error(
        "{path}: the scene file is larger than {limit} bytes; a scene is a few kilobytes of TOML"
    )]
    TooBig {
        /// The file.
        path: PathBuf,
        /// The limit (bytes).
        limit: u64,
    },
    /// The run would be larger than this machine (memory) or than a sane
    /// output; refused unless the caller allows large runs.
    #[error("{path}: `{key}`: {message}")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The key that sets the size (`resolution.dx`, `time.output_interval`).
        key: String,
        /// The estimate, the limit it exceeds, and how to proceed.
        message: String,
        /// The estimate the refusal is based on.
        estimate: Box<crate::SizeEstimate>,
    },
}

impl SceneLoadError {
    /// The key the error names, if it names one.
    pub fn key(&self) -> Option<&str> {
        match self {
            SceneLoadError::Invalid { key, .. }
            | SceneLoadError::TooLarge { key, .. }
            | SceneLoadError::Mesh { key, .. } => Some(key),
            _ => None,
        }
    }
}

impl Scene {
    /// True when the scene has a body: a solid other than a container or a
    /// plane (the solids whose state is reported and recorded).
    pub fn has_bodies(&self) -> bool {
        self.solids
            .iter()
            .any(|s| !matches!(s.shape, Shape::Container { .. } | Shape::Plane { .. }))
    }

    /// True when the fluid fills its domain and nothing can open a free
    /// surface in it: one fluid block covers the whole domain box, and each
    /// axis is periodic, the open boundary's flow axis, or closed at both ends
    /// by a wall (a container reaching that face, or a plane on it facing
    /// in). The fluid's volume is then fixed by the walls (weakly compressible:
    /// to O(Ma²)), so any particle that free-surface detection flags is a
    /// hole in the particle distribution, not a surface. Such a scene runs
    /// without free-surface detection unless it names `[effects.free-surface]`.
    pub fn fluid_fills_domain(&self) -> bool {
        let d = &self.domain;
        let dim = d.min.len();
        let tol = 1e-9 * (0..dim).map(|k| d.max[k] - d.min[k]).fold(0.0, f64::max);
        let covered = self
            .fluid_blocks
            .iter()
            .any(|b| (0..dim).all(|k| b.min[k] <= d.min[k] + tol && b.max[k] >= d.max[k] - tol));
        let closed = |k: usize, upper: bool| {
            let face = if upper { d.max[k] } else { d.min[k] };
            self.solids.iter().any(|s| match &s.shape {
                Shape::Container { min, max } => {
                    if upper {
                        max[k] <= face + tol
                    } else {
                        min[k] >= face - tol
                    }
                }
                Shape::Plane { point, normal } => {
                    // A wall on this face with its normal into the fluid.
                    let n = normal.iter().map(|v| v * v).sum::<f64>().sqrt();
                    let along = if upper { -normal[k] } else { normal[k] };
                    n > 0.0 && along >= n * (1.0 - 1e-9) && (point[k] - face).abs() <= tol
                }
                _ => false,
            })
        };
        let open_axis = self.open_boundary.as_ref().map(|o| o.axis as usize);
        covered
            && (0..dim).all(|k| {
                d.periodic.get(k).copied().unwrap_or(false)
                    || open_axis == Some(k)
                    || (closed(k, false) && closed(k, true))
            })
    }

    /// Read (with the bounds of [`crate::read_scene_text`]) and validate a
    /// scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneLoadError> {
        let text = crate::read_scene_text(path)?;
        Scene::parse(&text, path)
    }

    /// Parse and validate scene text; `path` names the scene in messages,
    /// and a relative motion table (`[solid.motion] type = "table"`) is read
    /// from `path`'s directory.
    pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneLoadError> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| SceneLoadError::Parse {
            path: path.to_owned(),
            message: e.to_string().trim_end().to_string(),
        })?;
        scene.check(path)?;
        scene.read_motion_tables(path)?;
        scene.read_meshes(path)?;
        Ok(scene)
    }

    /// Read every `type = "table"` motion's CSV file (relative paths against
    /// the directory of `path`, the scene file).
    fn read_motion_tables(&mut self, path: &Path) -> Result<(), SceneLoadError> {
        let dim = self.dim;
        let dir = path.parent().unwrap_or(Path::new(""));
        for (i, s) in self.solids.iter_mut().enumerate() {
            if let Some(crate::Motion::Table { file, rows }) = s.motion.as_mut() {
                let resolved = if file.is_absolute() {
                    file.clone()
                } else {
                    dir.join(&*file)
                };
                *rows = crate::motion::PoseTable::read(&resolved, dim).map_err(|message| {
                    SceneLoadError::Invalid {
                        path: path.to_owned(),
                        key: format!("solid[{i}].motion.file"),
                        message,
                    }
                })?;
            }
        }
        Ok(())
    }

    /// Read and check every `type = "mesh"` shape's STL file (relative
    /// paths against the directory of `path`, the scene file).
    fn read_meshes(&mut self, path: &Path) -> Result<(), SceneLoadError> {
        let dir = path.parent().unwrap_or(Path::new(""));
        for (i, s) in self.solids.iter_mut().enumerate() {
            if let Shape::Mesh { file, mesh, .. } = &mut s.shape {
                let resolved = if file.is_absolute() {
                    file.clone()
                } else {
                    dir.join(&*file)
                };
                let m = crate::mesh::TriangleMesh::read_stl(&resolved).map_err(|source| {
                    SceneLoadError::Mesh {
                        path: path.to_owned(),
                        key: format!("solid[{i}].shape.file"),
                        source: Box::new(source),
                    }
                })?;
                *mesh = Some(std::sync::Arc::new(m));
            }
        }
        Ok(())
    }

    /// Validate the scene (again, e.g. after a command-line override of
    /// `time.end`): every value in range and consistent. Cheap; no lattice
    /// is walked (see [`Scene::preflight`] for the size checks).
    pub fn check(&self, path: &Path) -> Result<(), SceneLoadError> {
        self.validate()
            .map_err(|(key, message)| SceneLoadError::Invalid {
                path: path.to_owned(),
                key,
                message,
            })
    }

    /// The sound speed c0 (m/s).
    pub fn c0(&self) -> f64 {
        match &self.fluid {
            Some(f) => {
                f.c0.or(f.reference_velocity.map(|u| 10.0 * u))
                    .unwrap_or(0.0)
            }
            None => 0.0,
        }
    }

    /// The reference velocity U (m/s): given, or c0/10.
    pub fn reference_velocity(&self) -> f64 {
        match &self.fluid {
            Some(f) => f.reference_velocity.unwrap_or(self.c0() / 10.0),
            None => 0.0,
        }
    }

    /// Smoothing length h = (h/Δx) Δx (m).
    pub fn h(&self) -> f64 {
        self.resolution.h_over_dx * self.resolution.dx
    }

    /// Kinematic viscosity ν (m²/s) of the laminar viscosity effect, if present.
    pub fn nu(&self) -> Option<f64> {
        let v = self.effects.viscosity.as_ref()?;
        v.nu.or_else(|| {
            let re = v.reynolds?;
            let l = v.length?;
            Some(self.reference_velocity() * l / re)
        })
    }
}

impl Solid {
    /// The body's reference point (m, three entries, z = 0 in 2D): the motion's
    /// pivot where it names one, a free body's centre of gravity (area
    /// centroid plus `cog_offset`), else the shape's centre (the centroid of a
    /// polygon's vertices). Poses, velocities and torques refer to it.
    pub fn reference_point(&self) -> [f64; 3] {
        let mut c = [0.0; 3];
        let put = |c: &mut [f64; 3], v: &[f64]| {
            for (k, x) in v.iter().take(3).enumerate() {
                c[k] = *x;
            }
        };
        if let Some(p) = self.motion.as_ref().and_then(|m| m.pivot()) {
            put(&mut c, p);
            return c;
        }
        if let Some(m) = self.motion.as_ref().filter(|m| m.is_free()) {
            let (g, o) = (self.shape.centroid(), m.cog_offset());
            return [g[0] + o[0], g[1] + o[1], g[2] + o[2]];
        }
        match &self.shape {
            Shape::Circle { center, .. } => put(&mut c, center),
            Shape::Ellipse { center, .. } => put(&mut c, center),
            Shape::Rectangle { min, max } | Shape::Container { min, max } => {
                let mid: Vec<f64> = min.iter().zip(max).map(|(a, b)| 0.5 * (a + b)).collect();
                put(&mut c, &mid);
            }
            Shape::Plane { point, .. } => put(&mut c, point),
            Shape::Polygon { vertices } => {
                let n = vertices.len().max(1) as f64;
                c[0] = vertices.iter().map(|p| p[0]).sum::<f64>() / n;
                c[1] = vertices.iter().map(|p| p[1]).sum::<f64>() / n;
            }
            Shape::Mesh { .. } | Shape::Hull { .. } => c = self.shape.centroid(),
        }
        c
    }
}

impl Shape {
    /// The area (volume) centroid of a closed body (m, three entries; the
    /// polygon's by the shoelace formula, the others their centre).
    pub fn centroid(&self) -> [f64; 3] {
        let mut c = [0.0; 3];
        match self {
            Shape::Polygon { vertices } => {
                let n = vertices.len();
                let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
                for i in 0..n {
                    let (p, q) = (vertices[i], vertices[(i + 1) % n]);
                    let cr = p[0] * q[1] - q[0] * p[1];
                    a += cr;
                    cx += (p[0] + q[0]) * cr;
                    cy += (p[1] + q[1]) * cr;
                }
                if a != 0.0 {
                    c[0] = cx / (3.0 * a);
                    c[1] = cy / (3.0 * a);
                }
            }
            Shape::Circle { center, .. } => {
                for (k, x) in center.iter().take(3).enumerate() {
                    c[k] = *x;
                }
            }
            Shape::Ellipse { center, .. } => {
                c[0] = center[0];
                c[1] = center[1];
            }
            Shape::Rectangle { min, max } | Shape::Container { min, max } => {
                for (k, (a, b)) in min.iter().zip(max).take(3).enumerate() {
                    c[k] = 0.5 * (a + b);
                }
            }
            Shape::Plane { point, .. } => {
                for (k, x) in point.iter().take(3).enumerate() {
                    c[k] = *x;
                }
            }
            Shape::Mesh { offset, mesh, .. } => {
                let g = mesh.as_ref().map_or([0.0; 3], |m| m.centroid());
                c = std::array::from_fn(|k| g[k] + offset[k]);
            }
            Shape::Hull { .. } => {
                if let Some((h, o)) = self.hull() {
                    let g = h.centroid();
                    c = std::array::from_fn(|k| g[k] + o[k]);
                }
            }
        }
        c
    }

    /// The shape's `type` as written in the scene (`"container"`, `"circle"` …).
    pub fn kind(&self) -> &'static str {
        match self {
            Shape::Container { .. } => "container",
            Shape::Plane { .. } => "plane",
            Shape::Circle { .. } => "circle",
            Shape::Rectangle { .. } => "rectangle",
            Shape::Ellipse { .. } => "ellipse",
            Shape::Polygon { .. } => "polygon",
            Shape::Mesh { .. } => "mesh",
            Shape::Hull { .. } => "hull",
        }
    }
}
