//! CRS conversions against independent values: a table made once with pyproj
//! (`tools/gen_crs_fixture.py`) and the geo-trax drone trajectories, whose lat/lon and local
//! coordinates (EPSG:5186) must agree to about a centimetre.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step

use roadtwin::static_stage::crs::{CrsConverter, WorldFrame};
use std::path::PathBuf;

#[test]
fn projections_agree_with_pyproj_to_the_millimetre() {
    let text = include_str!("data/crs_pyproj.csv");
    let mut n = 0;
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (epsg, geo) = (f[0], f[1]);
        let v: Vec<f64> = f[2..].iter().map(|s| s.parse().unwrap()).collect();
        let (lat, lon, x, y) = (v[0], v[1], v[2], v[3]);
        let fwd = CrsConverter::new(&format!("EPSG:{geo}"), &format!("EPSG:{epsg}")).unwrap();
        let (px, py) = fwd.convert(lon, lat).unwrap();
        // Projected units may be feet: 1 mm is 0.0033 ft, so 1e-3 in any unit is at least as strict.
        assert!(
            (px - x).abs() < 1e-3 && (py - y).abs() < 1e-3,
            "EPSG:{epsg}: ({px}, {py}) vs ({x}, {y})"
        );
        let back = CrsConverter::new(&format!("EPSG:{epsg}"), &format!("EPSG:{geo}")).unwrap();
        let (blon, blat) = back.convert(x, y).unwrap();
        assert!((blat - lat).abs() < 1e-8 && (blon - lon).abs() < 1e-8);
        n += 1;
    }
    assert_eq!(n, 45);
}

#[test]
fn world_frame_round_trips_through_enu() {
    let anchor = [587_400.0, 4_390_000.0, 290.0];
    let w = WorldFrame::epsg("EPSG:32617", anchor).unwrap();
    assert!(
        (w.enu.origin.lat_deg - 39.66).abs() < 0.05 && (w.enu.origin.lon_deg + 79.98).abs() < 0.05,
        "{:?}",
        w.enu.origin
    );
    let e0 = w.enu_from_crs(anchor).unwrap();
    assert!(e0.norm() < 1e-6);
    for (dx, dy, dz) in [(30.0, -20.0, 1.5), (-60.0, 45.0, 0.0), (0.0, 100.0, -2.0)] {
        let p = [anchor[0] + dx, anchor[1] + dy, anchor[2] + dz];
        let e = w.enu_from_crs(p).unwrap();
        // UTM grid and ENU differ by the meridian convergence (~0.6 deg here) and the scale factor.
        assert!(
            ((e.x * e.x + e.y * e.y).sqrt() - (dx * dx + dy * dy).sqrt()).abs()
                < 0.05 * (dx.abs() + dy.abs()) + 1e-3
        );
        let mut batch = [p];
        w.enu_from_crs_batch(&mut batch).unwrap();
        assert!(
            (nalgebra::Vector3::from(batch[0]) - e).norm() < 1e-9,
            "batch and single agree"
        );
        let back = w.crs_from_enu(&e).unwrap();
        for k in 0..3 {
            assert!((back[k] - p[k]).abs() < 1e-6, "{back:?} vs {p:?}");
        }
    }
    assert!(WorldFrame::epsg("EPSG:999999", anchor).is_err());
    assert!(WorldFrame::local(None).is_err());
}

#[test]
fn drone_lat_lon_matches_its_local_coordinates() {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/fixtures/drone_trajectories/geo_trax/U_video_cut.csv");
    if !p.exists() {
        assert!(
            std::env::var_os("CI").is_none(),
            "{} missing in CI",
            p.display()
        );
        eprintln!("skipping: {} not found", p.display());
        return;
    }
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (ilat, ilon, ix, iy) = (
        col("Latitude"),
        col("Longitude"),
        col("Local_X"),
        col("Local_Y"),
    );
    let conv = CrsConverter::new("EPSG:4326", "EPSG:5186").unwrap();
    let (mut n, mut worst) = (0, 0.0f64);
    for l in lines.step_by(7) {
        let f: Vec<&str> = l.split(',').collect();
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        let (x, y) = conv.convert(num(ilon), num(ilat)).unwrap();
        worst = worst.max((x - num(ix)).hypot(y - num(iy)));
        n += 1;
    }
    assert!(n > 2000);
    assert!(
        worst < 0.015,
        "worst {worst} m over {n} rows (the fixture README measured 0.011 m)"
    );
}
