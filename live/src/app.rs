//! The routes: `/` (the page), `/frame.png`, `/probes.png`, `/status.json`.

use crate::http::Response;
use crate::render::{self, FrameQuery, FrameRenderError, Rendered, Snapshot};
use crate::store::Store;
use serde_json::json;
use sph_render::Image;
use sph_scene::{bodies_of_scene, Body};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// The page (inline JS and CSS; no other resource).
pub const PAGE: &str = include_str!("page.html");
/// Pictures kept (different fields or ranges of the newest frames).
const CACHE: usize = 6;

#[derive(Debug, Default)]
struct RenderState {
    cache: VecDeque<(String, Rendered)>,
    vorticity: Option<(u64, crate::render::LiveField, Arc<Vec<f64>>)>,
}

#[derive(Debug, Default)]
struct RenderStats {
    count: u64,
    last_ms: f64,
    last_particles: usize,
    max_ms: f64,
}

/// The live view's state as the HTTP threads see it.
#[derive(Debug)]
pub struct App {
    store: Arc<Store>,
    bodies: Vec<Body>,
    /// The scene's domain in x–y, `[x0, y0, x1, y1]`: what the pictures frame.
    domain: Option<[f64; 4]>,
    scene: Option<String>,
    status_file: Option<PathBuf>,
    url: String,
    renders: Mutex<RenderState>,
    stats: Mutex<RenderStats>,
}

impl App {
    /// An app over `store`; `scene` (TOML text) gives the walls and bodies.
    pub fn new(
        store: Arc<Store>,
        scene: Option<&str>,
        status_file: Option<PathBuf>,
        url: String,
    ) -> Self {
        let domain = scene
            .and_then(|t| sph_scene::Scene::parse(t, std::path::Path::new("scene.toml")).ok())
            .and_then(|s| {
                let (lo, hi) = (&s.domain.min, &s.domain.max);
                (lo.len() >= 2 && hi.len() >= 2).then(|| [lo[0], lo[1], hi[0], hi[1]])
            });
        Self {
            store,
            bodies: scene.map(bodies_of_scene).unwrap_or_default(),
            domain,
            scene: scene.map(str::to_string),
            status_file,
            url,
            renders: Mutex::new(RenderState::default()),
            stats: Mutex::new(RenderStats::default()),
        }
    }

    /// Answer `path?query`.
    pub fn handle(&self, path: &str, query: &str) -> Response {
        match path {
            "/" | "/index.html" => Response::new(200, "text/html; charset=utf-8", PAGE),
            "/frame.png" => self.frame(query),
            "/probes.png" => self.probes(query),
            "/status.json" => Response::new(
                200,
                "application/json",
                self.status().to_string().into_bytes(),
            ),
            "/favicon.ico" => Response::new(204, "image/x-icon", Vec::new()),
            _ => Response::text(404, format!("no such page: {path}\n")),
        }
    }

    /// The status document.
    pub fn status(&self) -> serde_json::Value {
        let render = {
            let r = self.stats.lock().unwrap_or_else(|e| e.into_inner());
            json!({
                "count": r.count,
                "last_ms": r.last_ms,
                "max_ms": r.max_ms,
                "last_particles": r.last_particles,
            })
        };
        let l = self.store.lock();
        let mut v = crate::status::status_json(
            &l,
            &self.url,
            self.store.uptime(),
            render,
            self.status_file.as_deref(),
        );
        if let (Some(h), Some(o)) = (&l.probes, v.as_object_mut()) {
            let probes: Vec<_> = h
                .series
                .iter()
                .map(|s| {
                    json!({
                        "name": s.name,
                        "samples": s.samples.len(),
                        "time": s.samples.last().map(|x| x.0),
                    })
                })
                .collect();
            o.insert(
                "probes".into(),
                json!({ "received": h.received, "dropped": h.dropped, "series": probes }),
            );
        }
        v
    }

    /// The probe series plotted (`/probes.png?only=NAME,…`): one panel per
    /// probe, two columns, the newest [`crate::store::PROBE_HISTORY`]
    /// samples of each.
    pub fn probe_plot(&self, query: &str) -> Result<Vec<u8>, String> {
        let only: Vec<String> = query
            .split('&')
            .filter_map(|kv| kv.strip_prefix("only="))
            .flat_map(|v| {
                crate::render::url_decode(v)
                    .split(',')
                    .filter(|n| !n.is_empty())
                    .map(str::to_string)
                    .collect::<Vec<_>>()
            })
            .collect();
        let series = {
            let l = self.store.lock();
            let Some(h) = &l.probes else {
                return Err("this run's scene has no probes (or live-view has no --scene)".into());
            };
            if let Some(n) = only
                .iter()
                .find(|n| !h.series.iter().any(|s| &s.name == *n))
            {
                return Err(format!("only={n}: no such probe"));
            }
            h.series
                .iter()
                .filter(|s| only.is_empty() || only.contains(&s.name))
                .cloned()
                .collect::<Vec<_>>()
        };
        let panels = sph_render::plot::probe_panels(&series, None);
        let img = sph_render::plot::draw_panels(&panels, panels.len().min(2));
        Ok(render::encode_png(&img))
    }

    fn probes(&self, query: &str) -> Response {
        match self.probe_plot(query) {
            Ok(png) => Response::new(200, "image/png", png),
            Err(e) => Response::text(404, format!("{e}\n")),
        }
    }

    /// Draw (or take from the cache) the picture for `query`.
    pub fn picture(&self, q: &FrameQuery) -> Result<Rendered, FrameRenderError> {
        self.store.touch();
        let (snap, body_states) = {
            let l = self.store.lock();
            (Snapshot::of(&l), l.bodies.clone())
        };
        let index = snap.index(q.field);
        let key = format!(
            "{q:?} {index:?} {:?}",
            body_states.as_ref().map(|b| b.header.index)
        );
        // One render at a time: two tabs never double the CPU taken from the run.
        let mut r = self.renders.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, hit)) = r.cache.iter().find(|(k, _)| *k == key) {
            return Ok(hit.clone());
        }
        let mut vort = r.vorticity.take();
        // Each body at its newest published pose (the solver sends a
        // frame's body states just before the frame itself).
        let posed = match (&self.scene, &body_states) {
            (Some(text), Some(b)) => Some(sph_scene::bodies_of_scene_at(text, |k| {
                b.records
                    .iter()
                    .find(|r| r.id as usize == k)
                    .map(|r| sph_scene::DrawnPose {
                        position: r.position,
                        angle: r.angle,
                        orientation: r.orientation,
                    })
            })),
            _ => None,
        };
        let out = render::render(
            &snap,
            q,
            posed.as_deref().unwrap_or(&self.bodies),
            self.domain,
            &mut vort,
        );
        r.vorticity = vort;
        let out = out?;
        if let Ok(mut s) = self.stats.lock() {
            s.count += 1;
            s.last_ms = out.ms;
            s.max_ms = s.max_ms.max(out.ms);
            s.last_particles = out.particles;
        }
        if r.cache.len() == CACHE {
            r.cache.pop_front();
        }
        r.cache.push_back((key, out.clone()));
        Ok(out)
    }

    fn frame(&self, query: &str) -> Response {
        let q = match FrameQuery::parse(query) {
            Ok(q) => q,
            Err(e) => return Response::text(400, format!("{e}\n")),
        };
        match self.picture(&q) {
            Ok(p) => {
                let mut resp = Response::new(200, "image/png", Vec::new());
                resp.body = p.png.clone();
                resp.headers.push(format!("X-Frame-Index: {}", p.index));
                resp.headers.push(format!("X-Render-Ms: {:.1}", p.ms));
                resp
            }
            Err(e) => {
                // A picture saying what is missing, so the page's <img> shows it.
                let mut img = Image::new(q.width, (q.width * 3 / 5).max(120));
                img.text(30, 30, 2, &format!("waiting: {e}"), [80, 80, 80]);
                let mut resp = Response::new(200, "image/png", render::encode_png(&img));
                resp.headers.push("X-Frame-Index: none".into());
                resp
            }
        }
    }
}
