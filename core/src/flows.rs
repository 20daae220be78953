//! Analytic velocity fields (kinematic scenes, FTLE validation). Filled in by the FTLE work.
