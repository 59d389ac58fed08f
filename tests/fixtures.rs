//! Readers against real files from public projects in `../shared/fixtures` (see its README for
//! where each came from and the expected values used here). Without that folder (a user's
//! machine) these tests say so and pass; in CI (CI set) a missing folder or file fails.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

use roadtwin::formats::{colmap, gcp_list, las, ply};
use std::path::PathBuf;

mod common;
use common::fixtures;

fn fixture(rel: &str) -> Option<PathBuf> {
    let p = fixtures()?.join(rel);
    assert!(p.exists(), "fixture {} is missing", p.display());
    Some(p)
}

#[test]
fn colmap_text_and_binary_agree_point_for_point() {
    let (Some(text), Some(bin)) = (
        fixture("colmap/statue_of_liberty/text"),
        fixture("colmap/statue_of_liberty/bin"),
    ) else {
        return;
    };
    let t = colmap::read_text_model(&text).expect("text model");
    let b = colmap::read_binary(&bin).expect("binary model");
    assert_eq!(t.cameras.len(), 1);
    let c = &b.cameras[0];
    assert_eq!(
        (c.id, c.model.as_str(), c.width_px, c.height_px),
        (1, "SIMPLE_RADIAL", 800, 1200)
    );
    assert_eq!(c.params[0], 2395.646389027504);
    assert!((t.cameras[0].params[3] - (-0.684122)).abs() < 1e-6);
    assert_eq!(t.images.len(), 40);
    assert_eq!(t.images.iter().map(|i| i.points2d).sum::<usize>(), 33_275);
    assert_eq!(
        t.images.iter().map(|i| i.points2d_observed).sum::<usize>(),
        7_760
    );
    assert_eq!(b.images.len(), 40);
    for (x, y) in t.images.iter().zip(&b.images) {
        assert_eq!(
            (x.id, &x.name, x.camera_id, x.points2d, x.points2d_observed),
            (y.id, &y.name, y.camera_id, y.points2d, y.points2d_observed)
        );
        for k in 0..4 {
            assert!((x.qvec_wxyz[k] - y.qvec_wxyz[k]).abs() < 1e-5);
        }
        for k in 0..3 {
            assert!((x.tvec[k] - y.tvec[k]).abs() < 1e-5);
        }
    }
    assert_eq!(t.points.len(), 1_816);
    assert_eq!(b.points.len(), 1_816);
    for (x, y) in t.points.iter().zip(&b.points) {
        assert_eq!(
            (x.id, x.xyz, x.rgb, x.track_length),
            (y.id, y.xyz, y.rgb, y.track_length)
        );
    }
    let mean_track =
        t.points.iter().map(|p| p.track_length).sum::<usize>() as f64 / t.points.len() as f64;
    assert!((mean_track - 4.2731).abs() < 1e-4);
    // read_model prefers the binary encoding and yields a coloured cloud.
    assert_eq!(
        colmap::read_model(&bin)
            .expect("model")
            .to_point_cloud()
            .len(),
        1_816
    );
}

#[test]
fn real_plys_read() {
    let (Some(sparse), Some(example)) = (
        fixture("ply/openmvs_sceaux_castle/Sparse.ply"),
        fixture("ply/rerun_example/example.ply"),
    ) else {
        return;
    };
    let c = ply::read(&sparse).expect("Sparse.ply");
    assert_eq!(c.len(), 12_683);
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in &c.positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    for (k, (a, b)) in [(-8.567, 6.847), (-40.963, 7.148), (-3.286, 2.153)]
        .iter()
        .enumerate()
    {
        assert!(
            (lo[k] - a).abs() < 1e-3 && (hi[k] - b).abs() < 1e-3,
            "axis {k}: {} {}",
            lo[k],
            hi[k]
        );
    }
    let colors = c.colors.as_ref().expect("rgb");
    let mean_r = colors.iter().map(|c| c[0] as f64).sum::<f64>() / colors.len() as f64;
    assert!((mean_r - 100.3).abs() < 0.1, "{mean_r}");
    // ASCII, a comment before the format line, normals, trailing spaces.
    let e = ply::read(&example).expect("example.ply");
    assert_eq!(e.len(), 36);
    assert!(e.normals.is_some() && e.colors.is_some());
    // A mesh PLY reads its vertices and skips the faces.
    if let Some(mesh) = fixture("ply/openmvs_sceaux_castle/scene_mesh.ply") {
        assert_eq!(ply::read(&mesh).expect("scene_mesh.ply").len(), 7_378);
    }
}

#[test]
fn real_gcp_lists_read() {
    let (Some(copr), Some(bellus), Some(nocoord)) = (
        fixture("gcp/odm_copr/gcp_list.txt"),
        fixture("gcp/odm_bellus/gcp_list.txt"),
        fixture("gcp/odm_copr/gcp_list_nocoord.txt"),
    ) else {
        return;
    };
    let g = gcp_list::read(&copr).expect("copr");
    assert_eq!(
        g.crs,
        "+proj=utm +zone=11 +ellps=WGS84 +datum=WGS84 +units=m +no_defs"
    );
    assert_eq!(g.observations.len(), 27);
    let names: std::collections::BTreeSet<_> = g
        .observations
        .iter()
        .filter_map(|o| o.gcp_name.clone())
        .collect();
    assert_eq!(names.len(), 10);
    let b = gcp_list::read(&bellus).expect("bellus");
    assert_eq!(b.crs, "WGS84 UTM 17N");
    assert_eq!(b.observations.len(), 4);
    assert!(b
        .observations
        .iter()
        .all(|o| o.gcp_name.is_none() && (345.0..352.0).contains(&o.point_in_world[2])));
    let e = gcp_list::read(&nocoord)
        .expect_err("no coordinates")
        .to_string();
    assert!(e.contains("gcp_list_nocoord.txt"), "{e}");
}

#[test]
fn las_and_laz_samples_agree() {
    let (Some(las_p), Some(laz_p), Some(tile)) = (
        fixture("las/autzen.las"),
        fixture("las/autzen.laz"),
        fixture("las/32-1-472-150-76.laz"),
    ) else {
        return;
    };
    let a = las::read(&las_p).expect("autzen.las");
    let z = las::read(&laz_p).expect("autzen.laz");
    assert_eq!((a.point_format, z.point_format), (1, 3));
    assert_eq!(a.cloud.len(), 106);
    assert_eq!(a.cloud.positions, z.cloud.positions);
    assert_eq!(a.cloud.labels, z.cloud.labels);
    assert_eq!((a.epsg, z.epsg), (Some(2994), Some(2994)));
    assert!(a.cloud.colors.is_none());
    assert!(z
        .cloud
        .colors
        .as_ref()
        .expect("format 3 has colour")
        .iter()
        .all(|c| *c == [0, 0, 0]));
    let (lo, hi) = a.cloud.positions.iter().fold(
        ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(mut lo, mut hi), p| {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
            (lo, hi)
        },
    );
    assert!(
        (lo[0] - 635_616.31).abs() < 0.006 && (hi[2] - 536.84).abs() < 0.006,
        "{lo:?} {hi:?}"
    );
    let t = las::read(&tile).expect("tile");
    assert_eq!(t.cloud.len(), 5_658);
    assert_eq!((t.epsg, t.vertical_epsg), (Some(25832), Some(5941)));
    let classes: std::collections::BTreeSet<u8> =
        t.cloud.labels.expect("labels").into_iter().collect();
    assert_eq!(classes, [1, 2, 7, 9].into_iter().collect());
}

#[test]
fn malformed_las_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.las");
    std::fs::write(&p, b"LASF but nothing else").unwrap();
    let e = las::read(&p).expect_err("truncated header").to_string();
    assert!(e.contains("bad.las"), "{e}");
    if let Some(src) = fixture("las/autzen.las") {
        let bytes = std::fs::read(src).unwrap();
        let cut = dir.path().join("cut.las");
        std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
        let e = las::read(&cut).expect_err("truncated points").to_string();
        assert!(e.contains("cut.las") && e.contains("106"), "{e}");
    }
}

/// The geo-trax drone table (Songdo) as UAV ground truth: every row read, lat/lon through
/// EPSG:5186 onto the table's own Local_X/Y, headings from the motion, and a twin made from the
/// truth itself scoring perfectly on it.
#[test]
fn a_geotrax_drone_table_is_uav_ground_truth() {
    use roadtwin::boxes::truth::Truth;
    use roadtwin::eval::truth::{FrameTruth, LeftOut};
    use roadtwin::eval::twin::evaluate;
    let Some(p) = fixture("drone_trajectories/geo_trax/U_video_cut.csv") else {
        return;
    };
    let rows = roadtwin::formats::geotrax::read(&p).unwrap();
    assert_eq!(rows.len(), 19_787);
    let ids: std::collections::BTreeSet<u64> = rows.iter().map(|r| r.id).collect();
    assert_eq!(ids.len(), 144);
    assert!(rows
        .iter()
        .all(|r| r.class != roadtwin::domain::RoadUserClass::Pedestrian));
    let frame =
        roadtwin::static_stage::crs::WorldFrame::epsg("EPSG:5186", [170_200.0, 532_250.0, 0.0])
            .unwrap();
    let mut worst = 0.0f64;
    let xy: Vec<[f64; 2]> = rows
        .iter()
        .map(|r| {
            let p = frame
                .crs_from_geodetic(&roadtwin::geometry::geodesy::Geodetic {
                    lat_deg: r.lat_deg,
                    lon_deg: r.lon_deg,
                    h_m: 0.0,
                })
                .unwrap();
            let l = r.local_xy.unwrap();
            worst = worst.max((p[0] - l[0]).hypot(p[1] - l[1]));
            [p[0], p[1]]
        })
        .collect();
    assert!(worst < 0.015, "lat/lon vs Local_X/Y: {worst} m");
    let t0 = rows.iter().map(|r| r.timestamp_s).fold(f64::MAX, f64::min);
    let u = roadtwin::eval::uav::footprints(&rows, &xy, t0);
    assert_eq!(u.samples.len(), rows.len());
    let truth = Truth::new(&u.samples);
    // Speeds from the footprints' path against the table's own Vehicle_Speed (km/h), over the
    // middle second of each moving vehicle.
    let mut diffs = Vec::new();
    for r in rows
        .iter()
        .filter(|r| r.speed_kmh.is_some_and(|v| v > 10.0))
    {
        let t = r.timestamp_s - t0;
        if let Some(l) =
            truth.path_length_m(roadtwin::domain::TrackId(r.id as u32), t - 0.5, t + 0.5)
        {
            diffs.push((3.6 * l - r.speed_kmh.unwrap()).abs());
        }
    }
    diffs.sort_by(f64::total_cmp);
    let median = diffs[diffs.len() / 2];
    println!(
        "geo-trax: {} rows, {} vehicles ({} never move, {} without a size), lat/lon within {:.3} m of Local_X/Y, speeds from the path vs Vehicle_Speed: median |diff| {median:.2} km/h over {}",
        rows.len(),
        ids.len(),
        u.heading_unknown.len(),
        u.size_unknown.len(),
        worst,
        diffs.len()
    );
    assert!(median < 2.0, "median speed difference {median} km/h");

    // A twin made from the truth: every error zero, MOTA and IDF1 100 %.
    let tracks: Vec<roadtwin::formats::tracks_csv::TrackRow> = u
        .samples
        .iter()
        .map(|s| {
            let c = s.center_xy();
            let (l, w) = roadtwin::boxes::truth::size(s);
            roadtwin::formats::tracks_csv::TrackRow {
                time_s: s.time_s,
                frame: (s.time_s * 30.0).round() as u32,
                camera: "uav".into(),
                id: 1000 + s.id.0 as u64,
                class: s.class,
                xyz: [c[0], c[1], 0.0],
                heading_rad: roadtwin::boxes::truth::heading(s),
                size_m: [l, w, f64::NAN],
                speed_mps: 0.0,
                corners_xy: s.corners_xy,
                interpolated: false,
            }
        })
        .collect();
    let mut times: Vec<f64> = u.samples.iter().map(|s| s.time_s).collect();
    times.sort_by(f64::total_cmp);
    times.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    let frames: Vec<FrameTruth> = times
        .iter()
        .enumerate()
        .map(|(k, &t)| FrameTruth {
            camera: 0,
            frame: k as u32,
            time_s: t,
            shown: truth
                .ids()
                .filter(|id| truth.at(*id, t).is_some())
                .map(|id| (id, true))
                .collect(),
        })
        .collect();
    let a = evaluate(
        &tracks,
        &truth,
        &frames,
        LeftOut::default(),
        2.0,
        &[[170_200.0, 532_250.0]],
        &[u.heading_unknown.clone(), u.size_unknown.clone()].concat(),
    );
    // (Truth interpolated over a vehicle's missing frames counts too.)
    assert!(a.mot.objects >= rows.len());
    assert_eq!(a.mot.matches, a.mot.objects);
    assert_eq!((a.mot.mota, a.mot.idf1), (1.0, 1.0));
    assert!((a.hota.hota - 1.0).abs() < 1e-12);
    assert!(
        a.localization.iter().all(|l| l.max_cm < 1e-6),
        "{:?}",
        a.localization
    );
    assert!(
        a.dimensions
            .iter()
            .all(|d| d.length_pct < 1e-6 && d.width_pct < 1e-6),
        "{:?}",
        a.dimensions
    );
}
