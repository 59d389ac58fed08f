//! glTF 2.0 binary (`scene.glb`): the static cloud (a POINTS primitive with COLOR_0,
//! downsampled to a budget), every road user as a node with its class's box mesh scaled to the
//! track's size and animated over the scene's time (translation and rotation, linear, at most
//! one key per `key_interval_s`; scale 0 before and after the road user is seen, as glTF has no
//! visibility), the cameras (perspective, posed), and the georeference in the scene's
//! `extras`.
//!
//! glTF is y-up: a local ENU point (e, n, u) is written as (e, u, -n), so a viewer shows the
//! ground level with north away from the default view. Times are seconds from the scene's
//! start. The file passes the Khronos glTF Validator with no errors or warnings (a test runs
//! it).

use super::{enu_heading, ExportError, SceneInfo};
use crate::domain::{PointCloud, RoadUserClass};
use crate::formats::atomic::AtomicFile;
use crate::formats::FormatError;
use crate::geometry::camera::Intrinsics;
use crate::tracking::kinematics::Trajectory;
use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde_json::{json, Value};
use std::io::Write;
use std::path::Path;

/// Settings of [`write`].
#[derive(Clone, Copy, Debug)]
pub struct GlbOptions {
    /// At most this many cloud points ([`super::budget_subset`] when the cloud is larger).
    pub point_budget: usize,
    /// At most one animation key per this interval, s.
    pub key_interval_s: f64,
}

impl Default for GlbOptions {
    fn default() -> Self {
        GlbOptions {
            point_budget: 500_000,
            key_interval_s: 0.1,
        }
    }
}

/// A camera for the glTF scene.
pub struct GlbCamera<'a> {
    /// The camera's name.
    pub name: &'a str,
    /// Camera (x right, y down, z forward) to local ENU.
    pub enu_from_camera: Isometry3<f64>,
    /// Its intrinsics (the perspective camera's field of view and aspect).
    pub intrinsics: &'a Intrinsics,
}

/// What was written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GlbSummary {
    /// Cloud points written.
    pub points: usize,
    /// Road users written.
    pub road_users: usize,
    /// Cameras written.
    pub cameras: usize,
    /// Nodes in the scene.
    pub nodes: usize,
    /// The animation's length, s.
    pub duration_s: f64,
    /// The file's size, bytes.
    pub bytes: usize,
}

/// glTF axes from ENU axes: (e, n, u) -> (e, u, -n).
fn gltf_from_enu() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0)
}

fn to_gltf(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.z as f32, -v.y as f32]
}

/// The class's colour (linear RGB).
pub fn class_color(c: RoadUserClass) -> [f32; 3] {
    match c {
        RoadUserClass::Car => [0.10, 0.35, 0.85],
        RoadUserClass::Bus => [0.95, 0.65, 0.05],
        RoadUserClass::Truck => [0.55, 0.25, 0.70],
        RoadUserClass::Pedestrian => [0.90, 0.15, 0.15],
        RoadUserClass::Bicyclist => [0.10, 0.70, 0.30],
        RoadUserClass::Motorcyclist => [0.05, 0.70, 0.75],
    }
}

/// The binary chunk and the JSON arrays that describe it.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    /// A float accessor of `n`-component elements (SCALAR, VEC3, VEC4), with min and max.
    fn floats(&mut self, data: &[f32], n: usize, target: Option<u32>, bounds: bool) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let kind = match n {
            1 => "SCALAR",
            3 => "VEC3",
            4 => "VEC4",
            _ => unreachable!(),
        };
        let mut a = json!({"bufferView": view, "componentType": 5126, "count": data.len() / n, "type": kind});
        if bounds {
            let mut lo = vec![f32::INFINITY; n];
            let mut hi = vec![f32::NEG_INFINITY; n];
            for e in data.chunks(n) {
                for k in 0..n {
                    lo[k] = lo[k].min(e[k]);
                    hi[k] = hi[k].max(e[k]);
                }
            }
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }
}

/// A box with its base on the origin: x in [-0.5, 0.5] (length), y in [0, 1] (height), z in
/// [-0.5, 0.5] (width); 24 vertices with face normals, 36 indices.
fn unit_box() -> (Vec<f32>, Vec<f32>, Vec<u16>) {
    let mut pos = Vec::new();
    let mut nrm = Vec::new();
    let mut idx = Vec::new();
    // (normal, two in-face axes) per face, corners counter-clockwise seen from outside.
    let faces: [([f32; 3], [f32; 3], [f32; 3]); 6] = [
        ([1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]),
        ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
        ([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]),
        ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
    ];
    for (n, u, v) in faces {
        let base = (pos.len() / 3) as u16;
        for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let p: [f32; 3] =
                std::array::from_fn(|k| 0.5 * n[k] + 0.5 * su * u[k] + 0.5 * sv * v[k]);
            pos.extend_from_slice(&[p[0], p[1] + 0.5, p[2]]);
            nrm.extend_from_slice(&n);
        }
        idx.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    (pos, nrm, idx)
}

/// Builds the GLB bytes.
pub fn to_bytes(
    trajectories: &[Trajectory],
    cloud_enu: Option<&PointCloud>,
    cameras: &[GlbCamera],
    scene: &SceneInfo,
    opts: &GlbOptions,
) -> Result<(Vec<u8>, GlbSummary), ExportError> {
    let mut b = Builder::default();
    let mut meshes = Vec::new();
    let mut materials = Vec::new();
    let mut nodes: Vec<Value> = Vec::new();
    let mut gl_cameras = Vec::new();
    let mut summary = GlbSummary::default();

    // The cloud.
    let mut root_children = Vec::new();
    if let Some(cloud) = cloud_enu.filter(|c| !c.is_empty()) {
        let n = cloud.len();
        let keep = super::budget_subset(n, opts.point_budget);
        let mut pos = Vec::with_capacity(keep.len() * 3);
        let mut col = Vec::with_capacity(keep.len() * 4);
        for &i in &keep {
            let p = cloud.positions[i];
            pos.extend_from_slice(&to_gltf(&Vector3::from(p)));
            let c = cloud.colors.as_ref().map_or([180, 180, 180], |c| c[i]);
            col.extend_from_slice(&[c[0], c[1], c[2], 255]);
        }
        let pa = b.floats(&pos, 3, Some(34962), true);
        let cv = b.view(&col, Some(34962));
        b.accessors.push(json!({"bufferView": cv, "componentType": 5121, "normalized": true, "count": keep.len(), "type": "VEC4"}));
        let ca = b.accessors.len() - 1;
        materials.push(json!({"name": "cloud", "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0}}));
        meshes.push(json!({"name": "cloud", "primitives": [{"attributes": {"POSITION": pa, "COLOR_0": ca}, "mode": 0, "material": materials.len() - 1}]}));
        nodes.push(json!({"name": "cloud", "mesh": meshes.len() - 1}));
        root_children.push(nodes.len() - 1);
        summary.points = keep.len();
    }

    // One box mesh per class that occurs.
    let (bp, bn, bi) = unit_box();
    let mut present = [false; 6];
    for t in trajectories {
        present[t.class.index()] = true;
    }
    let mut box_accessors = None;
    let mut mesh_of_class = [usize::MAX; 6];
    for c in RoadUserClass::ALL {
        if !present[c.index()] {
            continue;
        }
        let (pa, na, ia) = *box_accessors.get_or_insert_with(|| {
            let pa = b.floats(&bp, 3, Some(34962), true);
            let na = b.floats(&bn, 3, Some(34962), false);
            let ib: Vec<u8> = bi.iter().flat_map(|v| v.to_le_bytes()).collect();
            let iv = b.view(&ib, Some(34963));
            b.accessors.push(json!({"bufferView": iv, "componentType": 5123, "count": bi.len(), "type": "SCALAR"}));
            (pa, na, b.accessors.len() - 1)
        });
        let [r, g, bl] = class_color(c);
        materials.push(json!({"name": c.name(), "pbrMetallicRoughness": {"baseColorFactor": [r, g, bl, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.6}}));
        meshes.push(json!({"name": c.name(), "primitives": [{"attributes": {"POSITION": pa, "NORMAL": na}, "indices": ia, "material": materials.len() - 1}]}));
        mesh_of_class[c.index()] = meshes.len() - 1;
    }

    // Road users, animated.
    let mut channels = Vec::new();
    let mut samplers = Vec::new();
    let mut duration = 0.0f64;
    for t in trajectories {
        let keys = keys(t, scene, opts.key_interval_s)?;
        if keys.is_empty() {
            continue;
        }
        let [l, w, h] = t.size_m;
        let size = [l as f32, h as f32, w as f32];
        let first = &keys[0];
        nodes.push(json!({
            "name": super::xosc::entity_name(t),
            "mesh": mesh_of_class[t.class.index()],
            "translation": first.1,
            "rotation": first.2,
            "scale": [0.0, 0.0, 0.0],
            "extras": {"id": t.id.0, "class": t.class.name(), "length_m": l, "width_m": w, "height_m": h},
        }));
        let node = nodes.len() - 1;
        root_children.push(node);
        let times: Vec<f32> = keys.iter().map(|k| k.0).collect();
        let trans: Vec<f32> = keys.iter().flat_map(|k| k.1).collect();
        let rots: Vec<f32> = keys.iter().flat_map(|k| k.2).collect();
        let ta = b.floats(&times, 1, None, true);
        let tra = b.floats(&trans, 3, None, false);
        let ra = b.floats(&rots, 4, None, false);
        samplers.push(json!({"input": ta, "output": tra, "interpolation": "LINEAR"}));
        channels.push(
            json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": "translation"}}),
        );
        samplers.push(json!({"input": ta, "output": ra, "interpolation": "LINEAR"}));
        channels.push(
            json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": "rotation"}}),
        );
        // Shown from its first key to its last.
        let (t0, t1) = (times[0], *times.last().expect("keys"));
        let mut st = Vec::new();
        let mut sv = Vec::new();
        if t0 > 0.0 {
            st.push(0.0f32);
            sv.extend_from_slice(&[0.0f32; 3]);
        }
        st.push(t0);
        sv.extend_from_slice(&size);
        st.push(t1 + 1e-3);
        sv.extend_from_slice(&[0.0f32; 3]);
        let sa = b.floats(&st, 1, None, true);
        let sva = b.floats(&sv, 3, None, false);
        samplers.push(json!({"input": sa, "output": sva, "interpolation": "STEP"}));
        channels.push(
            json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": "scale"}}),
        );
        duration = duration.max(t1 as f64 + 1e-3);
        summary.road_users += 1;
    }

    // Cameras: glTF's look down -z with y up.
    let gl_from_cam = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    for c in cameras {
        let r = gltf_from_enu()
            * c.enu_from_camera.rotation.to_rotation_matrix().matrix()
            * gl_from_cam;
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
        let tr = to_gltf(&c.enu_from_camera.translation.vector);
        let i = c.intrinsics;
        let yfov = 2.0 * ((i.height_px as f64 / 2.0) / i.fy_px).atan();
        gl_cameras.push(json!({"name": c.name, "type": "perspective", "perspective": {
            "yfov": yfov, "aspectRatio": i.width_px as f64 / i.height_px as f64, "znear": 0.1, "zfar": 2000.0}}));
        nodes.push(
            json!({"name": c.name, "camera": gl_cameras.len() - 1, "translation": tr,
            "rotation": [q.i as f32, q.j as f32, q.k as f32, q.w as f32]}),
        );
        root_children.push(nodes.len() - 1);
        summary.cameras += 1;
    }

    let g = scene.frame.enu.origin;
    nodes.push(json!({"name": scene.name, "children": root_children}));
    let root = nodes.len() - 1;
    summary.nodes = nodes.len();
    summary.duration_s = duration;
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": format!("roadtwin {}", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"name": scene.name, "nodes": [root], "extras": {
            "georeference": {
                "crs": scene.frame.crs,
                "origin_lat_deg": g.lat_deg, "origin_lon_deg": g.lon_deg, "origin_h_m": g.h_m,
                "origin_in_crs": scene.frame.enu_origin_in_crs,
                "frame": "local ENU at the origin; glTF x = east, y = up, z = -north (metres)",
            },
            "time_origin_s": scene.start_s,
            "road_users": summary.road_users,
        }}],
        "nodes": nodes,
        "buffers": [{"byteLength": 0}],
    });
    if !meshes.is_empty() {
        doc["meshes"] = json!(meshes);
        doc["materials"] = json!(materials);
    }
    if !gl_cameras.is_empty() {
        doc["cameras"] = json!(gl_cameras);
    }
    if !channels.is_empty() {
        doc["animations"] =
            json!([{"name": "traffic", "channels": channels, "samplers": samplers}]);
    }
    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    if b.bin.is_empty() {
        doc.as_object_mut().expect("object").remove("buffers");
    } else {
        doc["buffers"][0]["byteLength"] = json!(b.bin.len());
        doc["bufferViews"] = json!(b.views);
        doc["accessors"] = json!(b.accessors);
    }
    let mut js = serde_json::to_vec(&doc).expect("json");
    while !js.len().is_multiple_of(4) {
        js.push(b' ');
    }
    let total = 12 + 8 + js.len() + if b.bin.is_empty() { 0 } else { 8 + b.bin.len() };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(js.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&js);
    if !b.bin.is_empty() {
        out.extend_from_slice(&(b.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&b.bin);
    }
    summary.bytes = out.len();
    Ok((out, summary))
}

/// An animation key: time, translation, rotation (x y z w).
type Key = (f32, [f32; 3], [f32; 4]);

/// Animation keys of a road user: (time from the scene's start, glTF translation, rotation
/// quaternion x y z w), at most one per `interval_s`, headings unwrapped so that consecutive
/// quaternions never interpolate the long way round.
fn keys(t: &Trajectory, scene: &SceneInfo, interval_s: f64) -> Result<Vec<Key>, ExportError> {
    let enu = super::enu_points(t, scene.frame)?;
    let mut out: Vec<Key> = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    let mut prev_q: Option<UnitQuaternion<f64>> = None;
    let n = t.points.len();
    for (k, (p, e)) in t.points.iter().zip(&enu).enumerate() {
        let time = (p.time_s - scene.start_s).max(0.0);
        if k + 1 < n && time - last_t < interval_s - 1e-9 {
            continue;
        }
        if time <= last_t {
            continue;
        }
        last_t = time;
        let h = enu_heading(
            scene.frame,
            [p.center_xy.x, p.center_xy.y, p.z],
            e,
            p.heading_rad,
        )?;
        // A turn by h about glTF's +y takes +x (east) towards -z (north).
        let mut q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), h);
        if let Some(pq) = prev_q {
            if pq.coords.dot(&q.coords) < 0.0 {
                q = UnitQuaternion::new_unchecked(-q.into_inner());
            }
        }
        prev_q = Some(q);
        out.push((
            time as f32,
            to_gltf(e),
            [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
        ));
    }
    // f32 times must stay strictly increasing.
    out.dedup_by(|b, a| b.0 <= a.0);
    Ok(out)
}

/// Writes `scene.glb` atomically.
pub fn write(
    path: &Path,
    trajectories: &[Trajectory],
    cloud_enu: Option<&PointCloud>,
    cameras: &[GlbCamera],
    scene: &SceneInfo,
    opts: &GlbOptions,
) -> Result<GlbSummary, ExportError> {
    let (bytes, summary) = to_bytes(trajectories, cloud_enu, cameras, scene, opts)?;
    let mut f = AtomicFile::create(path)?;
    f.write_all(&bytes).map_err(|source| FormatError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    f.commit()?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::TrackId;
    use crate::tracking::kinematics::TrackPoint;
    use nalgebra::Vector2;

    #[test]
    fn rotation_keys_never_take_the_long_way_round() {
        // A heading that wraps from +pi to -pi while turning steadily left.
        let frame = crate::static_stage::crs::WorldFrame::local(Some([48.0, 16.0, 0.0])).unwrap();
        let names = vec!["cam".to_string()];
        let scene = SceneInfo {
            name: "t",
            frame: &frame,
            camera_names: &names,
            start_s: 0.0,
            end_s: 2.0,
        };
        let points = (0..=20)
            .map(|k| {
                let h = 2.8 + 0.05 * k as f64;
                TrackPoint {
                    time_s: k as f64 / 10.0,
                    camera: 0,
                    frame: k,
                    center_xy: Vector2::new(k as f64, 0.0),
                    z: 0.0,
                    heading_rad: (h + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI,
                    speed_mps: 1.0,
                    accel_mps2: 0.0,
                    yaw_rate_rad_s: 0.5,
                    interpolated: false,
                    instance: None,
                }
            })
            .collect();
        let t = Trajectory {
            id: TrackId(1),
            class: RoadUserClass::Car,
            size_m: [4.0, 2.0, 1.5],
            cameras: vec![0],
            points,
        };
        let k = keys(&t, &scene, 0.1).unwrap();
        assert_eq!(k.len(), 21);
        for w in k.windows(2) {
            let dot: f32 = (0..4).map(|i| w[0].2[i] * w[1].2[i]).sum();
            // 0.05 rad apart: cos(0.025) ~ 0.9997, never negative.
            assert!(dot > 0.999, "{dot}");
            assert!(w[1].0 > w[0].0);
        }
        // The y-up rotation of the first key turns glTF +x (east) to the heading.
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            k[0].2[3] as f64,
            k[0].2[0] as f64,
            k[0].2[1] as f64,
            k[0].2[2] as f64,
        ));
        let x = q * Vector3::x();
        // glTF (x, y, z) = (east, up, -north).
        assert!((x.x - 2.8f64.cos()).abs() < 1e-6 && (-x.z - 2.8f64.sin()).abs() < 1e-6);
    }
}
