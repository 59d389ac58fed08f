#!/usr/bin/env python3
"""Writes tests/data/crs_pyproj.csv: independent CRS conversions from pyproj (PROJ's Python
binding), generated once and committed, for tests/crs.rs.

Run: .venv/bin/pip install pyproj && .venv/bin/python tools/gen_crs_fixture.py
"""
import csv
import random

import pyproj

# (EPSG code, a lat/lon box inside its area of use)
CRSS = [
    (32617, (37.0, 42.0), (-81.0, -78.0)),    # WGS 84 / UTM 17N (West Virginia)
    (32633, (45.0, 55.0), (12.0, 17.0)),      # WGS 84 / UTM 33N
    (32755, (-40.0, -30.0), (144.0, 149.0)),  # WGS 84 / UTM 55S (southern hemisphere)
    (25832, (48.0, 55.0), (7.0, 12.0)),       # ETRS89 / UTM 32N
    (2263, (40.5, 41.0), (-74.2, -73.7)),     # NAD83 / New York Long Island (ftUS)
    (2994, (43.0, 46.0), (-123.5, -121.0)),   # NAD83(HARN) / Oregon GIC Lambert (ft)
    (27700, (50.5, 55.5), (-4.0, 1.0)),       # OSGB36 / British National Grid
    (2056, (46.0, 47.5), (6.5, 9.5)),         # CH1903+ / LV95
    (5186, (36.0, 38.0), (126.0, 128.0)),     # Korea 2000 / Central Belt 2010
]

rng = random.Random(20261212)
with open("tests/data/crs_pyproj.csv", "w", newline="") as f:
    w = csv.writer(f)
    # lat/lon are in the projected CRS's own geographic CRS (geo_epsg), so that the check is
    # about the projection alone: datum shifts to WGS 84 depend on which grids PROJ has.
    w.writerow(["epsg", "geo_epsg", "lat_deg", "lon_deg", "x", "y"])
    for code, (la0, la1), (lo0, lo1) in CRSS:
        crs = pyproj.CRS.from_epsg(code)
        geo = crs.geodetic_crs.to_epsg()
        t = pyproj.Transformer.from_crs(f"EPSG:{geo}", f"EPSG:{code}", always_xy=True)
        for _ in range(5):
            lat, lon = rng.uniform(la0, la1), rng.uniform(lo0, lo1)
            x, y = t.transform(lon, lat)
            w.writerow([code, geo, repr(lat), repr(lon), repr(x), repr(y)])
print("pyproj", pyproj.__version__, "PROJ", pyproj.proj_version_str)
