#!/usr/bin/env python3
"""Reads roadtwin's outputs back with the consumers users open them with, and checks them
against expectations that the Rust tests write as JSON.

  check_outputs.py rrd FILE.rrd EXPECT.json    `rerun rrd verify`, then the Rerun SDK's
                                               dataframe API: static cloud, GCPs, cameras,
                                               per-frame boxes and geo points
  check_outputs.py glb FILE.glb EXPECT.json    trimesh: named nodes, point count; the glTF
                                               JSON: animation length
  check_outputs.py xosc FILE.xosc XSD EXPECT.json   xmlschema against the ASAM XSD; entities,
                                               vertices, timing

Prints one JSON line with what it found; exit 1 on a mismatch (each listed on stderr).
"""
import json
import math
import os
import subprocess
import sys


def close(a, b, tol):
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(close(x, y, tol) for x, y in zip(a, b))
    return abs(float(a) - float(b)) <= tol


class Checker:
    def __init__(self):
        self.errors = []
        self.found = {}

    def expect(self, what, ok, detail=""):
        if not ok:
            self.errors.append(f"{what}: {detail}")

    def done(self):
        print(json.dumps(self.found, default=str))
        for e in self.errors:
            print("MISMATCH " + e, file=sys.stderr)
        sys.exit(1 if self.errors else 0)


def check_rrd(path, expect):
    import rerun as rr

    c = Checker()
    rerun_exe = os.path.join(os.path.dirname(sys.executable), "rerun")
    env = dict(os.environ, RERUN_ANALYTICS="0")
    v = subprocess.run([rerun_exe, "rrd", "verify", path], capture_output=True, text=True, env=env)
    c.found["verify_rc"] = v.returncode
    c.expect("rerun rrd verify", v.returncode == 0, v.stderr[-2000:])
    with rr.server.Server(host="127.0.0.1", datasets={"scene": [path]}) as srv:
        ds = srv.client().get_dataset("scene")
        st = ds.reader(index=None).to_arrow_table().to_pylist()
        static = {}
        for row in st:
            for k, val in row.items():
                if val is not None and k.startswith("/"):
                    static[k] = val
        n_cloud = len(static.get("/world/cloud:Points3D:positions", []))
        c.found["cloud_points"] = n_cloud
        c.expect("cloud points", n_cloud == expect["cloud_points"], f"{n_cloud} != {expect['cloud_points']}")
        ids = static.get("/world/cloud:Points3D:class_ids")
        if expect.get("cloud_classes"):
            c.expect("cloud class ids", ids is not None and sorted(set(ids)) == expect["cloud_classes"], str(ids and sorted(set(ids))))
        labels = static.get("/world/gcps:Points3D:labels", [])
        c.found["gcp_labels"] = labels
        c.expect("GCP labels", labels == expect["gcp_labels"], f"{labels} != {expect['gcp_labels']}")
        for cam in expect["cameras"]:
            res = static.get(f"/world/cameras/{cam['name']}:Pinhole:resolution")
            c.expect(f"camera {cam['name']} resolution", res is not None and close(res[0] if isinstance(res[0], list) else res, cam["resolution"], 1e-3), str(res))
            tr = static.get(f"/world/cameras/{cam['name']}:Transform3D:translation")
            c.expect(f"camera {cam['name']} position", tr is not None and close(tr[0] if isinstance(tr[0], list) else tr, cam["position"], 1e-3), str(tr))
        # Per frame: boxes and geo points on the `time` timeline.
        boxes = ds.filter_contents(["/world/road_users/boxes"]).reader(index="frame").to_arrow_table().to_pylist()
        by_frame = {}
        for row in boxes:
            if row.get("/world/road_users/boxes:Boxes3D:centers") is not None:
                by_frame.setdefault(int(row["frame"]), []).append(row)
        c.found["box_frames"] = len(by_frame)
        geo = ds.filter_contents(["/map/road_users"]).reader(index="frame").to_arrow_table().to_pylist()
        geo_by_frame = {}
        for row in geo:
            if row.get("/map/road_users:GeoPoints:positions") is not None:
                geo_by_frame.setdefault(int(row["frame"]), []).append(row)
        for f in expect["frames"]:
            rows = by_frame.get(f["frame"], [])
            # A frame index may repeat across cameras: match the row with the same labels.
            match = [r for r in rows if r["/world/road_users/boxes:Boxes3D:labels"] == f["labels"]]
            c.expect(f"frame {f['frame']} boxes", len(match) >= 1, f"labels {[r['/world/road_users/boxes:Boxes3D:labels'] for r in rows]} != {f['labels']}")
            if match:
                r = match[0]
                c.expect(f"frame {f['frame']} centres", close(r["/world/road_users/boxes:Boxes3D:centers"], f["centers"], 1e-3), str(r["/world/road_users/boxes:Boxes3D:centers"]))
                c.expect(f"frame {f['frame']} half sizes", close(r["/world/road_users/boxes:Boxes3D:half_sizes"], f["half_sizes"], 1e-4), str(r["/world/road_users/boxes:Boxes3D:half_sizes"]))
                c.expect(f"frame {f['frame']} time", abs(r["time"].total_seconds() - f["time_s"]) < 1e-6, str(r["time"]))
            g = [r for r in geo_by_frame.get(f["frame"], []) if len(r["/map/road_users:GeoPoints:positions"]) == len(f["lat_lon"])]
            c.expect(f"frame {f['frame']} geo points", any(close(r["/map/road_users:GeoPoints:positions"], f["lat_lon"], 1e-7) for r in g), str([r["/map/road_users:GeoPoints:positions"] for r in g]))
        tr = static.get("/world/trajectories:LineStrips3D:strips")
        c.found["trajectories"] = len(tr or [])
        c.expect("trajectories", len(tr or []) == expect["trajectories"], f"{len(tr or [])}")
    c.done()


def check_glb(path, expect):
    import struct

    import trimesh

    c = Checker()
    scene = trimesh.load(path, force="scene")
    names = set(scene.graph.nodes) - {scene.graph.base_frame}
    c.found["nodes"] = len(names)
    c.expect("named nodes", len(names) == expect["nodes"], f"{len(names)} != {expect['nodes']}: {sorted(names)[:20]}")
    points = sum(len(g.vertices) for g in scene.geometry.values() if isinstance(g, trimesh.PointCloud))
    c.found["points"] = points
    c.expect("cloud points", points == expect["points"], f"{points} != {expect['points']}")
    for n in expect.get("node_names", []):
        c.expect(f"node {n}", n in names, "missing")
    with open(path, "rb") as f:
        data = f.read()
    magic, _, _ = struct.unpack_from("<4sII", data, 0)
    length, kind = struct.unpack_from("<I4s", data, 12)
    doc = json.loads(data[20:20 + length])
    dur = 0.0
    for a in doc.get("animations", []):
        for s in a["samplers"]:
            dur = max(dur, doc["accessors"][s["input"]]["max"][0])
    c.found["duration_s"] = dur
    c.expect("animation length", abs(dur - expect["duration_s"]) < 1e-3, f"{dur} != {expect['duration_s']}")
    geo = doc["scenes"][0].get("extras", {}).get("georeference", {})
    c.expect("georeference crs", geo.get("crs") == expect["crs"], str(geo))
    c.expect("georeference origin", close([geo.get("origin_lat_deg", 0), geo.get("origin_lon_deg", 0)], expect["origin_lat_lon"], 1e-9), str(geo))
    c.done()


def check_xosc(path, xsd, expect):
    import xml.etree.ElementTree as ET

    import xmlschema

    c = Checker()
    schema = xmlschema.XMLSchema(xsd)
    errors = [str(e)[:500] for e in schema.iter_errors(path)]
    c.found["xsd_errors"] = len(errors)
    c.expect("XSD", not errors, "\n".join(errors[:5]))
    root = ET.parse(path).getroot()
    objs = root.findall("./Entities/ScenarioObject")
    c.found["entities"] = len(objs)
    c.expect("entities", len(objs) == expect["entities"], f"{len(objs)} != {expect['entities']}")
    for e in expect.get("entity_checks", []):
        obj = [o for o in objs if o.get("name") == e["name"]]
        c.expect(f"entity {e['name']}", len(obj) == 1, "missing")
        if not obj:
            continue
        kind = obj[0][0]
        c.expect(f"{e['name']} category", kind.get("vehicleCategory", kind.get("pedestrianCategory")) == e["category"], str(kind.attrib))
        d = kind.find("./BoundingBox/Dimensions").attrib
        c.expect(f"{e['name']} dimensions", close([d["length"], d["width"], d["height"]], e["dimensions"], 1e-3), str(d))
        groups = [g for g in root.iter("ManeuverGroup") if g.find("./Actors/EntityRef").get("entityRef") == e["name"]]
        c.expect(f"{e['name']} maneuver group", len(groups) == 1, str(len(groups)))
        if not groups:
            continue
        fta = groups[0].find(".//FollowTrajectoryAction")
        mode = fta.find("./TrajectoryFollowingMode").get("followingMode")
        c.expect(f"{e['name']} following mode", mode == "position", mode)
        verts = fta.findall(".//Polyline/Vertex")
        times = [float(v.get("time")) for v in verts]
        c.expect(f"{e['name']} times increase", all(b > a for a, b in zip(times, times[1:])), str(times[:10]))
        c.expect(f"{e['name']} first time", abs(times[0] - e["first_time_s"]) < 1e-3, str(times[0]))
        c.expect(f"{e['name']} last time", abs(times[-1] - e["last_time_s"]) < 1e-3, str(times[-1]))
        p = verts[0].find("./Position/WorldPosition").attrib
        c.expect(f"{e['name']} first position", close([p["x"], p["y"], p["h"]], e["first_xyh"], 2e-3), str(p))
    c.done()


def main():
    if len(sys.argv) < 4:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    kind = sys.argv[1]
    if kind == "rrd":
        check_rrd(sys.argv[2], json.load(open(sys.argv[3])))
    elif kind == "glb":
        check_glb(sys.argv[2], json.load(open(sys.argv[3])))
    elif kind == "xosc":
        check_xosc(sys.argv[2], sys.argv[3], json.load(open(sys.argv[4])))
    else:
        print(__doc__, file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
