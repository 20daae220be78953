//! Bodies from triangle meshes (`shape = { type = "mesh", file = "…" }`):
//! an STL file (ASCII or binary, read by `stl_io`) checked to be a closed,
//! consistently and outward oriented, non-degenerate surface, then queried
//! for inside tests and closest surface points by `parry3d-f64`'s
//! [`TriMesh`] (a bounding-volume hierarchy; inside/outside by the angle
//! weighted pseudo-normals of Bærentzen & Aanæs, exact for a closed oriented
//! mesh). Those two queries are all the ghost generation needs
//! ([`crate::SolidGeom::Mesh`]).
//!
//! The check runs before anything else looks at the mesh: every edge must be
//! shared by exactly two triangles that traverse it in opposite directions,
//! no triangle may have a zero area, and the enclosed volume must be positive
//! (the vertices of each triangle counter-clockwise seen from outside, the
//! STL convention; the facet normals stored in the file are ignored). The
//! first bad edge or triangle is named in the error ([`MeshLoadError`]).

use parry3d_f64::math::Point;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{TriMesh, TriMeshFlags};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The largest STL file read (256 MiB: some 5 million triangles in binary).
pub const MAX_STL_BYTES: u64 = 256 << 20;

/// A mesh that could not be read or is not a closed oriented surface; every
/// variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshLoadError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read mesh file: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not a regular file, or larger than [`MAX_STL_BYTES`].
    #[error("{path}: expected an STL file of at most {MAX_STL_BYTES} bytes, found {found}")]
    NotAnStlFile {
        /// The file.
        path: PathBuf,
        /// What it is instead.
        found: String,
    },
    /// The STL reader refused the content.
    #[error("{path}: not a readable STL file (ASCII or binary): {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The reader's message.
        message: String,
    },
    /// No triangles.
    #[error("{path}: the mesh has no triangles")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("{path}: triangle {triangle} has a non-finite vertex coordinate")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// Its index (0-based, in file order).
        triangle: usize,
    },
    /// A triangle with (numerically) zero area.
    #[error("{path}: triangle {triangle} is degenerate (zero area): {vertices:?}")]
    Degenerate {
        /// The file.
        path: PathBuf,
        /// Its index (0-based, in file order).
        triangle: usize,
        /// Its vertices (m).
        vertices: [[f64; 3]; 3],
    },
    /// An edge used by one triangle only: the surface has a hole.
    #[error(
        "{path}: the mesh is not closed: edge {from:?} → {to:?} of triangle {triangle} belongs to no other triangle"
    )]
    OpenEdge {
        /// The file.
        path: PathBuf,
        /// The triangle (0-based, in file order).
        triangle: usize,
        /// The edge's first vertex (m).
        from: [f64; 3],
        /// The edge's second vertex (m).
        to: [f64; 3],
    },
    /// An edge shared by more than two triangles (not a surface).
    #[error(
        "{path}: edge {from:?} → {to:?} of triangle {triangle} is shared by {count} triangles; a closed surface shares each edge between exactly two"
    )]
    NonManifoldEdge {
        /// The file.
        path: PathBuf,
        /// The triangle (0-based, in file order).
        triangle: usize,
        /// The edge's first vertex (m).
        from: [f64; 3],
        /// The edge's second vertex (m).
        to: [f64; 3],
        /// How many triangles share it.
        count: usize,
    },
    /// Two triangles traverse a shared edge in the same direction: their
    /// orientations disagree.
    #[error(
        "{path}: the mesh is not consistently oriented: triangles {first} and {triangle} both run along edge {from:?} → {to:?}"
    )]
    Misoriented {
        /// The file.
        path: PathBuf,
        /// The earlier triangle.
        first: usize,
        /// The later triangle.
        triangle: usize,
        /// The edge's first vertex (m).
        from: [f64; 3],
        /// The edge's second vertex (m).
        to: [f64; 3],
    },
    /// Consistently oriented, but inward: the enclosed volume is negative.
    #[error(
        "{path}: the triangles are oriented inward (enclosed volume {volume:e} m³ < 0); expected vertices counter-clockwise seen from outside"
    )]
    Inverted {
        /// The file.
        path: PathBuf,
        /// The signed volume (m³).
        volume: f64,
    },
}

/// A closed, outward oriented triangle mesh with its point queries.
#[derive(Clone)]
pub struct TriangleMesh {
    path: PathBuf,
    tri: TriMesh,
    volume: f64,
    centroid: [f64; 3],
}

impl std::fmt::Debug for TriangleMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TriangleMesh")
            .field("path", &self.path)
            .field("triangles", &self.tri.indices().len())
            .field("volume", &self.volume)
            .finish()
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl TriangleMesh {
    /// Read and check an STL file (ASCII or binary). `path` is named in
    /// every error.
    pub fn read_stl(path: &Path) -> Result<Self, MeshLoadError> {
        let read_err = |source| MeshLoadError::Read {
            path: path.to_owned(),
            source,
        };
        let meta = std::fs::metadata(path).map_err(read_err)?;
        if !meta.is_file() || meta.len() > MAX_STL_BYTES {
            let found = if meta.is_file() {
                format!("{} bytes", meta.len())
            } else {
                "no regular file".into()
            };
            return Err(MeshLoadError::NotAnStlFile {
                path: path.to_owned(),
                found,
            });
        }
        let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(read_err)?);
        let m = stl_io::read_stl(&mut f).map_err(|e| MeshLoadError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let vertices = m
            .vertices
            .iter()
            .map(|v| v.0.map(f64::from))
            .collect::<Vec<_>>();
        let triangles = m
            .faces
            .iter()
            .map(|t| t.vertices.map(|i| i as u32))
            .collect();
        Self::from_indexed(path, vertices, triangles)
    }

    /// Check an indexed mesh (vertices shared by index; triangles
    /// counter-clockwise seen from outside) and build its queries; `path`
    /// names it in errors.
    pub fn from_indexed(
        path: &Path,
        vertices: Vec<[f64; 3]>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Self, MeshLoadError> {
        let p = || path.to_owned();
        if triangles.is_empty() {
            return Err(MeshLoadError::Empty { path: p() });
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for (t, tri) in triangles.iter().enumerate() {
            for &i in tri {
                let Some(v) = vertices.get(i as usize) else {
                    return Err(MeshLoadError::Parse {
                        path: p(),
                        message: format!("triangle {t} names vertex {i}, which does not exist"),
                    });
                };
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(MeshLoadError::NonFinite {
                        path: p(),
                        triangle: t,
                    });
                }
                for k in 0..3 {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
        }
        let diag2 = dot(sub(hi, lo), sub(hi, lo));
        let corners = |tri: &[u32; 3]| tri.map(|i| vertices[i as usize]);
        // Twice the area below 1e-12 of the bounding box's squared diagonal
        // (a relative 1e-6 in length, ten times the f32 round-off of an STL
        // coordinate) is no area at all.
        for (t, tri) in triangles.iter().enumerate() {
            let [a, b, c] = corners(tri);
            let n = cross(sub(b, a), sub(c, a));
            if tri[0] == tri[1]
                || tri[1] == tri[2]
                || tri[0] == tri[2]
                || dot(n, n).sqrt() <= 1e-12 * diag2
            {
                return Err(MeshLoadError::Degenerate {
                    path: p(),
                    triangle: t,
                    vertices: [a, b, c],
                });
            }
        }
        check_edges(path, &vertices, &triangles)?;
        // Signed volume and centroid by tetrahedra from the origin.
        let (mut vol, mut c) = (0.0, [0.0; 3]);
        for tri in &triangles {
            let [a, b, cc] = corners(tri);
            let v6 = dot(a, cross(b, cc));
            vol += v6 / 6.0;
            for k in 0..3 {
                c[k] += v6 / 6.0 * (a[k] + b[k] + cc[k]) / 4.0;
            }
        }
        if vol.is_nan() || vol <= 0.0 {
            return Err(MeshLoadError::Inverted {
                path: p(),
                volume: vol,
            });
        }
        let pts = vertices
            .iter()
            .map(|v| Point::new(v[0], v[1], v[2]))
            .collect();
        let tri = TriMesh::with_flags(pts, triangles, TriMeshFlags::ORIENTED).map_err(|e| {
            MeshLoadError::Parse {
                path: p(),
                message: format!("{e:?}"),
            }
        })?;
        Ok(TriangleMesh {
            path: path.to_owned(),
            tri,
            volume: vol,
            centroid: c.map(|x| x / vol),
        })
    }

    /// The file it was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.tri.indices().len()
    }

    /// The enclosed volume (m³).
    pub fn volume(&self) -> f64 {
        self.volume
    }

    /// The centroid of the enclosed volume (m, mesh coordinates).
    pub fn centroid(&self) -> [f64; 3] {
        self.centroid
    }

    /// The mesh's bounding box `(min, max)` (m, mesh coordinates).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let b = self.tri.local_aabb();
        (
            [b.mins.x, b.mins.y, b.mins.z],
            [b.maxs.x, b.maxs.y, b.maxs.z],
        )
    }

    /// The closest surface point to `p` and whether `p` is inside (on the
    /// surface counts as inside), in mesh coordinates.
    pub fn project(&self, p: [f64; 3]) -> ([f64; 3], bool) {
        let q = self
            .tri
            .project_local_point(&Point::new(p[0], p[1], p[2]), false);
        ([q.point.x, q.point.y, q.point.z], q.is_inside)
    }

    /// True when `p` (mesh coordinates) is inside the closed surface.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let (lo, hi) = self.bounds();
        (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]) && self.project(p).1
    }

    /// The closest point of the surface to `p` (mesh coordinates).
    pub fn closest_surface_point(&self, p: [f64; 3]) -> [f64; 3] {
        self.project(p).0
    }
}

/// Every edge shared by exactly two triangles running along it in opposite
/// directions; the first offence in file order is the error.
fn check_edges(
    path: &Path,
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), MeshLoadError> {
    let mut undirected: HashMap<(u32, u32), usize> = HashMap::new();
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    let edges = |t: &[u32; 3]| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])];
    for (i, t) in triangles.iter().enumerate() {
        for (a, b) in edges(t) {
            *undirected.entry((a.min(b), a.max(b))).or_default() += 1;
            directed.entry((a, b)).or_insert(i);
        }
    }
    for (i, t) in triangles.iter().enumerate() {
        for (a, b) in edges(t) {
            let (from, to) = (vertices[a as usize], vertices[b as usize]);
            let path = path.to_owned();
            match undirected[&(a.min(b), a.max(b))] {
                1 => {
                    return Err(MeshLoadError::OpenEdge {
                        path,
                        triangle: i,
                        from,
                        to,
                    })
                }
                2 => {}
                count => {
                    return Err(MeshLoadError::NonManifoldEdge {
                        path,
                        triangle: i,
                        from,
                        to,
                        count,
                    })
                }
            }
            let first = directed[&(a, b)];
            if first != i {
                return Err(MeshLoadError::Misoriented {
                    path,
                    first,
                    triangle: i,
                    from,
                    to,
                });
            }
        }
    }
    Ok(())
}

/// Write triangles (each counter-clockwise seen from outside) as a binary
/// STL file (f32 coordinates, facet normals from the vertex order).
pub fn write_binary_stl(path: &Path, triangles: &[[[f64; 3]; 3]]) -> std::io::Result<()> {
    let tris: Vec<stl_io::Triangle> = triangles
        .iter()
        .map(|[a, b, c]| {
            let n = cross(sub(*b, *a), sub(*c, *a));
            let l = dot(n, n).sqrt().max(f64::MIN_POSITIVE);
            stl_io::Triangle {
                normal: stl_io::Normal::new(n.map(|x| (x / l) as f32)),
                vertices: [a, b, c].map(|v| stl_io::Vertex::new(v.map(|x| x as f32))),
            }
        })
        .collect();
    let mut f = std::fs::File::create(path)?;
    stl_io::write_stl(&mut f, tris.iter())
}

/// The triangles of an indexed mesh as vertex triples.
pub fn unindexed(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<[[f64; 3]; 3]> {
    triangles
        .iter()
        .map(|t| t.map(|i| vertices[i as usize]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit cube [0, 1]³ as 12 outward triangles.
    pub(crate) fn cube() -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let v: Vec<[f64; 3]> = (0..8)
            .map(|k| [(k & 1) as f64, (k >> 1 & 1) as f64, (k >> 2 & 1) as f64])
            .collect();
        // Faces as quads (a, b, c, d) counter-clockwise from outside.
        let quads = [
            [0, 2, 3, 1], // z = 0
            [4, 5, 7, 6], // z = 1
            [0, 1, 5, 4], // y = 0
            [2, 6, 7, 3], // y = 1
            [0, 4, 6, 2], // x = 0
            [1, 3, 7, 5], // x = 1
        ];
        let t = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        (v, t)
    }

    #[test]
    fn the_cube_has_unit_volume_and_centre_centroid() {
        let (v, t) = cube();
        let m = TriangleMesh::from_indexed(Path::new("cube"), v, t).expect("closed");
        assert!((m.volume() - 1.0).abs() < 1e-15);
        assert!(m.centroid().iter().all(|c| (c - 0.5).abs() < 1e-15));
    }

    #[test]
    fn a_flipped_triangle_is_named() {
        let (v, mut t) = cube();
        t[3].swap(1, 2);
        let e = TriangleMesh::from_indexed(Path::new("cube.stl"), v, t).expect_err("flipped");
        assert!(matches!(e, MeshLoadError::Misoriented { .. }), "{e}");
        assert!(e.to_string().contains("cube.stl"), "{e}");
    }

    #[test]
    fn an_inside_out_cube_is_refused() {
        let (v, mut t) = cube();
        t.iter_mut().for_each(|t| t.swap(1, 2));
        let e = TriangleMesh::from_indexed(Path::new("c"), v, t).expect_err("inverted");
        assert!(matches!(e, MeshLoadError::Inverted { .. }), "{e}");
    }

    #[test]
    fn a_zero_area_triangle_is_refused() {
        let (mut v, t) = cube();
        v.push([0.5, 0.5, 0.5]);
        let mut t2 = t.clone();
        t2.push([8, 8, 0]);
        let e = TriangleMesh::from_indexed(Path::new("c"), v, t2).expect_err("degenerate");
        assert!(
            matches!(e, MeshLoadError::Degenerate { triangle: 12, .. }),
            "{e}"
        );
    }
}
