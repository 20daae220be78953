//! Validation of a parsed scene: every value in range and consistent, each
//! error naming the key (a dotted path) and what was expected. Cheap checks
//! only; the size checks that walk lattices are in [`crate::preflight`].

use crate::{InitialPressure, InitialVelocity, Scene, SceneKind, Shape};

/// A failed check: `(key, what was expected)`.
type Check = Result<(), (String, String)>;

/// More time steps than this (a lower bound from the CFL limit, the fixed
/// `dt` or the output interval) is refused: at the solver's best 10⁶ steps/s
/// on a tiny scene it is about three hours, at a realistic 10³ steps/s
/// four months. `end = 1e300` or `output_interval = 1e-12` land here.
pub const MAX_STEPS: f64 = 1.0e10;

fn err(k: impl Into<String>, m: impl Into<String>) -> Check {
    Err((k.into(), m.into()))
}

fn vec_len(d: usize, k: &str, v: &[f64]) -> Check {
    if v.len() != d {
        return err(
            k,
            format!("expected {d} numbers (dim = {d}), found {}", v.len()),
        );
    }
    if v.iter().any(|x| !x.is_finite()) {
        return err(k, "expected finite numbers");
    }
    Ok(())
}

fn positive(k: &str, x: f64, what: &str) -> Check {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        err(k, format!("expected a positive {what}, found {x}"))
    }
}

impl Scene {
    pub(crate) fn validate(&self) -> Check {
        let d = self.dim;
        if d != 2 && d != 3 {
            return err("dim", format!("expected 2 or 3, found {d}"));
        }
        self.validate_domain()?;
        self.validate_time()?;
        self.validate_kind()?;
        self.validate_blocks()?;
        self.validate_solids()?;
        self.validate_effects()?;
        self.validate_ftle()?;
        if let Some(ob) = &self.open_boundary {
            let d = &self.domain;
            let support = 2.0 * self.h();
            ob.validate(
                self.dim,
                (&d.min, &d.max),
                &d.periodic,
                (self.resolution.dx, support),
            )?;
            let a = ob.axis.index();
            let blocks: Vec<(f64, f64)> = self
                .fluid_blocks
                .iter()
                .filter_map(|b| Some((*b.min.get(a)?, *b.max.get(a)?)))
                .collect();
            ob.validate_inflow_filled(&blocks, support)?;
        }
        if let Some(sp) = &self.splitting {
            sp.validate(self.dim)?;
        }
        crate::probes::validate_all(&self.probes, self.dim, (&self.domain.min, &self.domain.max))?;
        self.validate_run_length()
    }

    fn validate_domain(&self) -> Check {
        let d = self.dim;
        vec_len(d, "domain.min", &self.domain.min)?;
        vec_len(d, "domain.max", &self.domain.max)?;
        for k in 0..d {
            if self.domain.max[k] <= self.domain.min[k] {
                return err("domain.max", format!("must exceed domain.min on axis {k}"));
            }
        }
        if !self.domain.periodic.is_empty() && self.domain.periodic.len() != d {
            return err(
                "domain.periodic",
                format!(
                    "expected {d} booleans, found {}",
                    self.domain.periodic.len()
                ),
            );
        }
        positive("resolution.dx", self.resolution.dx, "length")?;
        let hr = self.resolution.h_over_dx;
        if !(hr.is_finite() && (1.0..=4.0).contains(&hr)) {
            return err(
                "resolution.h_over_dx",
                format!("expected a ratio in [1, 4], found {hr}"),
            );
        }
        for (k, &p) in self.domain.periodic.iter().enumerate() {
            let len = self.domain.max[k] - self.domain.min[k];
            if p && len < 2.0 * 2.0 * self.h() {
                return err(
                    "domain.periodic",
                    format!(
                        "periodic axis {k} is {len} long; it must be at least two kernel supports (4h = {})",
                        4.0 * self.h()
                    ),
                );
            }
        }
        Ok(())
    }

    fn validate_time(&self) -> Check {
        let t = &self.time;
        positive("time.end", t.end, "time")?;
        positive("time.output_interval", t.output_interval, "time")?;
        if t.output_interval > t.end {
            return err(
                "time.output_interval",
                format!(
                    "{} s exceeds time.end = {} s: the run would write only the t = 0 frame; expected an interval ≤ end",
                    t.output_interval, t.end
                ),
            );
        }
        if let Some(c) = t.cfl {
            if !(c.is_finite() && c > 0.0 && c <= 3.0) {
                return err(
                    "time.cfl",
                    format!("expected a number in (0, 3], found {c}"),
                );
            }
        }
        if t.pair_geometry != crate::PairGeometry::Frozen && t.integrator != crate::Integrator::Dual
        {
            return err(
                "time.pair_geometry",
                format!(
                    "`pair_geometry` chooses where dual time stepping's acoustic sub-steps take the pairs' kernel gradients; this scene's integrator is \"{}\". Expected integrator = \"dual\", or no `pair_geometry`",
                    match t.integrator {
                        crate::Integrator::Rk4 => "rk4",
                        crate::Integrator::Symplectic => "symplectic",
                        crate::Integrator::Dual => "dual",
                    }
                ),
            );
        }
        if t.integrator == crate::Integrator::Dual {
            // The acoustic sub-steps run only density, pressure, ghosts
            // (placed with a prescribed motion), momentum and gravity over
            // frozen pairs, and hold open-boundary buffers: a stage that
            // makes or removes particles inside a step or adds a force would
            // be skipped there.
            let unsupported = if self
                .solids
                .iter()
                .any(|s| s.motion.as_ref().is_some_and(|m| m.is_free()))
            {
                Some("a free body ([solid.motion] type = \"free\")")
            } else if self.splitting.is_some() {
                Some("[splitting]")
            } else if self.effects.wall_friction.is_some() {
                Some("[effects.wall-friction]")
            } else if self.kind == SceneKind::Kinematic {
                Some("kind = \"kinematic\"")
            } else if self
                .effects
                .shifting
                .as_ref()
                .is_some_and(|s| s.taylor_correction)
            {
                Some("[effects.shifting] taylor_correction")
            } else if self
                .effects
                .shifting
                .as_ref()
                .is_some_and(|s| s.near_walls != crate::scene::NearWalls::Full)
            {
                Some("[effects.shifting] near_walls other than \"full\"")
            } else {
                None
            };
            if let Some(what) = unsupported {
                return err(
                    "time.integrator",
                    format!(
                        "\"dual\" time stepping does not support {what}; expected \"rk4\" or \"symplectic\" for this scene"
                    ),
                );
            }
        }
        if let Some(w) = &self.effects.wall_friction {
            if !(w.nu.is_finite() && w.nu > 0.0) {
                return err(
                    "effects.wall-friction.nu",
                    format!(
                        "expected a positive kinematic viscosity (m²/s), found {}",
                        w.nu
                    ),
                );
            }
            if !(w.kappa.is_finite() && w.kappa > 0.0 && w.b.is_finite()) {
                return err(
                    "effects.wall-friction.kappa",
                    format!(
                        "expected κ > 0 and a finite B, found κ = {}, B = {}",
                        w.kappa, w.b
                    ),
                );
            }
            if self.solids.is_empty() {
                return err(
                    "effects.wall-friction",
                    "names wall friction but the scene has no [[solid]]",
                );
            }
        }
        Ok(())
    }

    fn validate_kind(&self) -> Check {
        let d = self.dim;
        match self.kind {
            SceneKind::Kinematic => {
                let Some(flow) = &self.flow else {
                    return err("flow", "a kinematic scene needs a [flow] table");
                };
                if let Some(fd) = flow.dim() {
                    if fd != d {
                        return err("flow.type", format!("this flow is {fd}D but dim = {d}"));
                    }
                }
                match self.time.dt {
                    Some(dt) if dt.is_finite() && dt > 0.0 => {}
                    _ => {
                        return err(
                            "time.dt",
                            "a kinematic scene needs a positive fixed time step",
                        )
                    }
                }
                if self.fluid_blocks.is_empty() {
                    return err(
                        "fluid-block",
                        "a kinematic scene needs at least one [[fluid-block]] of tracer particles",
                    );
                }
            }
            SceneKind::Sph => {
                let Some(f) = &self.fluid else {
                    return err("fluid", "an SPH scene needs a [fluid] table");
                };
                positive("fluid.rho0", f.rho0, "density")?;
                match (f.c0, f.reference_velocity) {
                    (Some(c), None) if c.is_finite() && c > 0.0 => {}
                    (None, Some(u)) if u.is_finite() && u > 0.0 => {}
                    (Some(_), Some(_)) => {
                        return err("fluid.c0", "give either c0 or reference_velocity, not both")
                    }
                    (None, None) => {
                        return err("fluid.c0", "expected c0 or reference_velocity (c0 = 10 U)")
                    }
                    _ => return err("fluid.c0", "expected a positive speed"),
                }
                if self.fluid_blocks.is_empty() {
                    return err(
                        "fluid-block",
                        "an SPH scene needs at least one [[fluid-block]]",
                    );
                }
            }
        }
        Ok(())
    }

    fn validate_blocks(&self) -> Check {
        let d = self.dim;
        let dx = self.resolution.dx;
        for (i, b) in self.fluid_blocks.iter().enumerate() {
            vec_len(d, &format!("fluid-block[{i}].min"), &b.min)?;
            vec_len(d, &format!("fluid-block[{i}].max"), &b.max)?;
            for k in 0..d {
                if b.max[k] <= b.min[k] {
                    return err(
                        format!("fluid-block[{i}].max"),
                        format!(
                            "must exceed min on every axis: axis {k} has max = {} ≤ min = {} (no fluid particles)",
                            b.max[k], b.min[k]
                        ),
                    );
                }
                if (b.max[k] - b.min[k]) / dx + 1e-9 < 1.0 {
                    return err(
                        format!("fluid-block[{i}]"),
                        format!(
                            "is {} wide on axis {k}, less than resolution.dx = {dx}: no lattice point fits (no fluid particles)",
                            b.max[k] - b.min[k]
                        ),
                    );
                }
            }
            match &b.velocity {
                InitialVelocity::Uniform { value } => {
                    vec_len(d, &format!("fluid-block[{i}].velocity.value"), value)?
                }
                InitialVelocity::TaylorGreen { u, length } => {
                    if d != 2 {
                        return err(
                            format!("fluid-block[{i}].velocity"),
                            "taylor-green is 2D only",
                        );
                    }
                    if !u.is_finite() {
                        return err(
                            format!("fluid-block[{i}].velocity.u"),
                            "expected a finite speed",
                        );
                    }
                    positive(
                        &format!("fluid-block[{i}].velocity.length"),
                        *length,
                        "length",
                    )?;
                }
                InitialVelocity::Rest => {}
            }
            if matches!(b.pressure, InitialPressure::Hydrostatic) && self.effects.gravity.is_none()
            {
                return err(
                    format!("fluid-block[{i}].pressure"),
                    "hydrostatic initial pressure needs the gravity effect",
                );
            }
            if let InitialPressure::Uniform(p) = b.pressure {
                if !p.is_finite() {
                    return err(
                        format!("fluid-block[{i}].pressure.uniform"),
                        "expected a finite pressure (Pa)",
                    );
                }
            }
        }
        Ok(())
    }

    fn validate_solids(&self) -> Check {
        let d = self.dim;
        for (i, s) in self.solids.iter().enumerate() {
            let k = format!("solid[{i}].shape");
            validate_shape(d, &k, &s.shape)?;
            if let Some(m) = &s.motion {
                self.validate_motion(i, s, m)?;
            }
            if let Some(c) = &s.coefficients {
                let k = format!("solid[{i}].coefficients");
                positive(&format!("{k}.speed"), c.speed, "speed (m/s)")?;
                positive(&format!("{k}.length"), c.length, "length (m)")?;
                vec_len(d, &format!("{k}.flow_direction"), &c.flow_direction)?;
                if c.flow_direction.iter().all(|x| *x == 0.0) {
                    return err(format!("{k}.flow_direction"), "must not be zero");
                }
            }
        }
        Ok(())
    }

    fn validate_motion(&self, i: usize, s: &crate::Solid, m: &crate::Motion) -> Check {
        use crate::Motion;
        let d = self.dim;
        let k = format!("solid[{i}].motion");
        if matches!(s.shape, Shape::Container { .. } | Shape::Plane { .. }) {
            return err(
                &k,
                format!(
                    "a {} cannot move; expected motion only on a body (circle, rectangle, ellipse, polygon)",
                    s.shape.kind()
                ),
            );
        }
        if self.kind != SceneKind::Sph {
            return err(&k, "moving bodies need kind = \"sph\"");
        }
        let ramp = |t: f64| -> Check {
            if t.is_finite() && t >= 0.0 {
                Ok(())
            } else {
                err(
                    format!("{k}.t_ramp"),
                    format!("expected a duration ≥ 0 s, found {t}"),
                )
            }
        };
        match m {
            Motion::Ramp { velocity, t_ramp } => {
                vec_len(d, &format!("{k}.velocity"), velocity)?;
                ramp(*t_ramp)
            }
            Motion::Rotation {
                omega,
                t_ramp,
                pivot,
            } => {
                if d != 2 {
                    return err(&k, "rotation is 2D only (about the plane's normal)");
                }
                if !omega.is_finite() {
                    return err(
                        format!("{k}.omega"),
                        "expected a finite angular velocity (rad/s)",
                    );
                }
                if let Some(p) = pivot {
                    vec_len(d, &format!("{k}.pivot"), p)?;
                }
                ramp(*t_ramp)
            }
            Motion::Table { file, .. } => {
                if file.as_os_str().is_empty() {
                    return err(format!("{k}.file"), "expected the path of a CSV file");
                }
                Ok(())
            }
            Motion::Free {
                density,
                density_ratio,
                cog_offset,
                velocity,
                omega,
            } => {
                if d == 3 && !matches!(s.shape, Shape::Circle { .. } | Shape::Rectangle { .. }) {
                    return err(
                        &k,
                        "a free body in 3D is a box (`rectangle`) or a sphere (`circle`)",
                    );
                }
                match (density, density_ratio) {
                    (Some(r), None) => positive(&format!("{k}.density"), *r, "density (kg/m³)")?,
                    (None, Some(r)) => {
                        positive(&format!("{k}.density_ratio"), *r, "density ratio to rho0")?
                    }
                    _ => return err(
                        &k,
                        "expected exactly one of `density` (kg/m³) and `density_ratio` (× rho0)",
                    ),
                }
                if let Shape::Polygon { vertices } = &s.shape {
                    let n = vertices.len();
                    let twice_area: f64 = (0..n)
                        .map(|i| {
                            let (p, q) = (vertices[i], vertices[(i + 1) % n]);
                            p[0] * q[1] - q[0] * p[1]
                        })
                        .sum();
                    if !(twice_area.abs() > 0.0) {
                        return err(
                            format!("solid[{i}].shape.vertices"),
                            "a free body needs a polygon with an area (its vertices are collinear)",
                        );
                    }
                }
                if let Some(v) = velocity {
                    vec_len(d, &format!("{k}.velocity"), v)?;
                }
                let key = format!("{k}.omega");
                match (d, omega) {
                    (_, None) => {}
                    (2, Some(crate::InitialSpin::Vector(v))) => {
                        return err(
                            key,
                            format!(
                                "a 2D body spins about the plane's normal: expected one number (rad/s, counter-clockwise), found a list of {}",
                                v.len()
                            ),
                        )
                    }
                    (3, Some(crate::InitialSpin::About(_))) => {
                        return err(
                            key,
                            "a 3D body's initial spin is a vector: expected [wx, wy, wz] (rad/s, scene frame), found one number",
                        )
                    }
                    (_, Some(crate::InitialSpin::Vector(v))) => vec_len(d, &key, v)?,
                    _ => {}
                }
                if !m.initial_spin().iter().all(|w| w.is_finite()) {
                    return err(key, "expected a finite angular velocity (rad/s)");
                }
                if let Some(o) = cog_offset {
                    vec_len(d, &format!("{k}.cog_offset"), o)?;
                    let g = s.reference_point();
                    let inside = if d == 3 {
                        crate::SolidGeom::<glam::DVec3>::from_shape(&s.shape)
                            .contains(glam::DVec3::from_array(g))
                    } else {
                        crate::Body::from_shape(&s.shape).is_some_and(|b| b.contains(g[0], g[1]))
                    };
                    if !inside {
                        return err(
                            format!("{k}.cog_offset"),
                            format!(
                                "the centre of gravity ({}, {}) is outside the body; expected an offset from the centroid that stays inside it",
                                g[0], g[1]
                            ),
                        );
                    }
                }
                Ok(())
            }
            Motion::Harmonic {
                amplitude,
                frequency,
                phase_deg,
            } => {
                vec_len(d, &format!("{k}.amplitude"), amplitude)?;
                positive(&format!("{k}.frequency"), *frequency, "frequency (Hz)")?;
                if !phase_deg.is_finite() {
                    return err(
                        format!("{k}.phase_deg"),
                        "expected a finite angle (degrees)",
                    );
                }
                Ok(())
            }
        }
    }

    fn validate_effects(&self) -> Check {
        let e = &self.effects;
        if let Some(g) = &e.gravity {
            vec_len(self.dim, "effects.gravity.g", &g.g)?;
        }
        if let Some(v) = &e.viscosity {
            match (v.nu, v.reynolds, v.length) {
                (Some(nu), None, None) if nu.is_finite() && nu > 0.0 => {}
                (None, Some(re), Some(l))
                    if re > 0.0 && l > 0.0 && re.is_finite() && l.is_finite() => {}
                _ => {
                    return err(
                        "effects.viscosity",
                        "expected either `nu` (> 0) or both `reynolds` and `length` (> 0)",
                    )
                }
            }
        }
        if let Some(a) = &e.artificial_viscosity {
            if !(a.alpha.is_finite() && a.alpha >= 0.0) {
                return err("effects.artificial-viscosity.alpha", "expected α ≥ 0");
            }
        }
        if let Some(dd) = &e.density_diffusion {
            if !(dd.delta.is_finite() && (0.0..=1.0).contains(&dd.delta)) {
                return err("effects.density-diffusion.delta", "expected δ in [0, 1]");
            }
        }
        if let Some(s) = &e.shifting {
            if !s.coefficient.is_finite() {
                return err("effects.shifting.coefficient", "expected a finite number");
            }
        }
        if let Some(fs) = &e.free_surface {
            if !(0.0 < fs.lambda_surface
                && fs.lambda_surface < fs.lambda_interior
                && fs.lambda_interior < 1.5)
            {
                return err(
                    "effects.free-surface",
                    "expected 0 < lambda_surface < lambda_interior < 1.5",
                );
            }
        }
        Ok(())
    }

    /// The run must end in fewer than [`MAX_STEPS`] steps: Δt is at most the
    /// CFL bound `cfl · h / c0` (or the fixed `dt`) and the output interval
    /// (output instants are hit exactly).
    fn validate_run_length(&self) -> Check {
        let t = &self.time;
        let max_dt = self.max_dt();
        let (key, limit) = if t.output_interval < max_dt {
            ("time.output_interval", t.output_interval)
        } else {
            ("time.end", max_dt)
        };
        let steps = t.end / limit;
        if steps > MAX_STEPS {
            return err(
                key,
                format!(
                    "the run would take at least {steps:.1e} time steps (end = {} s, Δt ≤ {limit:.3e} s), over the limit of {MAX_STEPS:.0e}; expected a shorter end time or a longer interval",
                    t.end
                ),
            );
        }
        Ok(())
    }

    /// The largest time step the scene allows (s): the fixed `dt` of a
    /// kinematic scene, else the acoustic CFL bound `cfl · h / c0`.
    pub fn max_dt(&self) -> f64 {
        let t = &self.time;
        match self.kind {
            SceneKind::Kinematic => t.dt.unwrap_or(f64::NAN),
            SceneKind::Sph => {
                let cfl = t.cfl.unwrap_or(match t.integrator {
                    crate::Integrator::Rk4 => 1.0,
                    crate::Integrator::Symplectic | crate::Integrator::Dual => 0.5,
                });
                cfl * self.h() / self.c0()
            }
        }
    }
}

/// Check a shape's coordinates against the dimension `d`; `k` is its key
/// (`solid[2].shape`, `splitting.shape`), named in the error.
pub(crate) fn validate_shape(d: usize, k: &str, shape: &Shape) -> Check {
    match shape {
        Shape::Container { min, max } | Shape::Rectangle { min, max } => {
            vec_len(d, &format!("{k}.min"), min)?;
            vec_len(d, &format!("{k}.max"), max)?;
            if (0..d).any(|a| max[a] <= min[a]) {
                return err(format!("{k}.max"), "must exceed min on every axis");
            }
        }
        Shape::Plane { point, normal } => {
            vec_len(d, &format!("{k}.point"), point)?;
            vec_len(d, &format!("{k}.normal"), normal)?;
            if normal.iter().map(|x| x * x).sum::<f64>() == 0.0 {
                return err(format!("{k}.normal"), "must not be zero");
            }
        }
        Shape::Circle { center, radius } => {
            vec_len(d, &format!("{k}.center"), center)?;
            if !(radius.is_finite() && *radius > 0.0) {
                return err(format!("{k}.radius"), "expected a positive length");
            }
        }
        Shape::Ellipse {
            center,
            semi_axes,
            angle_deg,
        } => {
            if d != 2 {
                return err(k, "ellipse is 2D only");
            }
            vec_len(d, &format!("{k}.center"), center)?;
            if semi_axes.iter().any(|a| !(a.is_finite() && *a > 0.0)) {
                return err(format!("{k}.semi_axes"), "expected positive lengths");
            }
            if !angle_deg.is_finite() {
                return err(format!("{k}.angle_deg"), "expected a finite angle");
            }
        }
        Shape::Mesh { file, offset, .. } => {
            if d != 3 {
                return err(
                    k,
                    format!("a mesh body is 3D only; this scene has dim = {d} (expected dim = 3)"),
                );
            }
            if file.as_os_str().is_empty() {
                return err(format!("{k}.file"), "expected the path of an STL file");
            }
            if offset.iter().any(|x| !x.is_finite()) {
                return err(format!("{k}.offset"), "expected finite numbers (m)");
            }
        }
        Shape::Hull { origin, .. } => {
            if d != 3 {
                return err(
                    k,
                    format!("a hull is 3D only; this scene has dim = {d} (expected dim = 3)"),
                );
            }
            if let Some((h, _)) = shape.hull() {
                h.validate().map_err(|(key, m)| (format!("{k}.{key}"), m))?;
            }
            if origin.iter().any(|x| !x.is_finite()) {
                return err(format!("{k}.origin"), "expected finite numbers (m)");
            }
        }
        Shape::Polygon { vertices } => {
            if d != 2 {
                return err(k, "polygon is 2D only");
            }
            if vertices.len() < 3 {
                return err(format!("{k}.vertices"), "expected at least 3 vertices");
            }
            if vertices.iter().flatten().any(|x| !x.is_finite()) {
                return err(format!("{k}.vertices"), "expected finite numbers");
            }
        }
    }
    Ok(())
}
