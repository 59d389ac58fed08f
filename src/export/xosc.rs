//! OpenSCENARIO 1.2 (`scenario.xosc`): one entity per road user (vehicle category and
//! bounding box from the track) that replays its trajectory with a FollowTrajectoryAction:
//! a Polyline of timed vertices (WorldPosition x, y, z, h), `followingMode="position"`, absolute
//! timing whose zero is the scene's start, so a simulator puts every road user where the twin
//! saw it. Each entity is teleported to its first vertex at Init and shown (VisibilityAction)
//! only between its first and last vertex.
//!
//! World positions are in the scene's local ENU frame (x east, y north, z up, metres from the
//! stored geodetic origin: the frame of `scene.glb` and `scene.rrd`), which the file header's
//! description names; headings counter-clockwise from east. A road user's reference point is
//! its footprint centre (OpenSCENARIO's vehicle convention is the rear axle: the bounding
//! box's centre is written at x = 0 so the box sits where the twin measured it).
//! The structure follows esmini's samples (`../shared/fixtures/openscenario/xosc/`); the file
//! validates against the ASAM OpenSCENARIO 1.2 XSD (a test checks it).

use super::{enu_heading, ExportError, SceneInfo};
use crate::domain::RoadUserClass;
use crate::formats::atomic::AtomicFile;
use crate::formats::FormatError;
use crate::tracking::kinematics::Trajectory;
use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

/// Settings of [`write`].
#[derive(Clone, Copy, Debug)]
pub struct XoscOptions {
    /// At most one vertex per this interval, s (the last is always kept).
    pub vertex_interval_s: f64,
    /// Road users shorter than this in time are left out, s.
    pub min_duration_s: f64,
}

impl Default for XoscOptions {
    fn default() -> Self {
        XoscOptions {
            vertex_interval_s: 0.1,
            min_duration_s: 0.5,
        }
    }
}

/// The entity name of a road user.
pub fn entity_name(t: &Trajectory) -> String {
    format!("{}_{}", t.class.name(), t.id.0)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn entity(out: &mut String, t: &Trajectory) {
    let [l, w, h] = t.size_m;
    let name = entity_name(t);
    let bbox = format!(
        r#"        <BoundingBox>
          <Center x="0" y="0" z="{:.3}"/>
          <Dimensions width="{w:.3}" length="{l:.3}" height="{h:.3}"/>
        </BoundingBox>
"#,
        h / 2.0
    );
    let _ = writeln!(out, r#"    <ScenarioObject name="{name}">"#);
    if t.class == RoadUserClass::Pedestrian {
        let _ = write!(
            out,
            r#"      <Pedestrian name="pedestrian" mass="75" model="pedestrian" pedestrianCategory="pedestrian">
        <ParameterDeclarations/>
{bbox}        <Properties/>
      </Pedestrian>
"#
        );
    } else {
        let (category, max_speed, wheel) = match t.class {
            RoadUserClass::Car => ("car", 70.0, 0.65),
            RoadUserClass::Bus => ("bus", 30.0, 1.0),
            RoadUserClass::Truck => ("truck", 30.0, 1.0),
            RoadUserClass::Bicyclist => ("bicycle", 15.0, 0.7),
            RoadUserClass::Motorcyclist => ("motorbike", 60.0, 0.6),
            RoadUserClass::Pedestrian => unreachable!(),
        };
        // Axles a quarter of the length from either end (the schema needs both).
        let axle = l / 4.0;
        let track = (w * 0.85).max(0.05);
        let _ = write!(
            out,
            r#"      <Vehicle name="{category}" vehicleCategory="{category}">
        <ParameterDeclarations/>
{bbox}        <Performance maxSpeed="{max_speed}" maxAcceleration="10" maxDeceleration="10"/>
        <Axles>
          <FrontAxle maxSteering="0.6" wheelDiameter="{wheel}" trackWidth="{track:.3}" positionX="{axle:.3}" positionZ="{:.3}"/>
          <RearAxle maxSteering="0" wheelDiameter="{wheel}" trackWidth="{track:.3}" positionX="{:.3}" positionZ="{:.3}"/>
        </Axles>
        <Properties/>
      </Vehicle>
"#,
            wheel / 2.0,
            -axle,
            wheel / 2.0
        );
    }
    out.push_str("    </ScenarioObject>\n");
}

fn sim_time_trigger(name: &str, t_s: f64) -> String {
    format!(
        r#"              <StartTrigger>
                <ConditionGroup>
                  <Condition name="{name}" delay="0" conditionEdge="none">
                    <ByValueCondition>
                      <SimulationTimeCondition value="{t_s:.3}" rule="greaterOrEqual"/>
                    </ByValueCondition>
                  </Condition>
                </ConditionGroup>
              </StartTrigger>
"#
    )
}

fn visibility(on: bool) -> String {
    format!(r#"<VisibilityAction graphics="{on}" traffic="{on}" sensors="{on}"/>"#)
}

/// The timed vertices of a trajectory in ENU: (time from the scene's start, x, y, z, h).
fn vertices(
    t: &Trajectory,
    scene: &SceneInfo,
    opts: &XoscOptions,
) -> Result<Vec<[f64; 5]>, ExportError> {
    let enu = super::enu_points(t, scene.frame)?;
    let mut out: Vec<[f64; 5]> = Vec::new();
    let n = t.points.len();
    for (k, (p, e)) in t.points.iter().zip(&enu).enumerate() {
        let time = p.time_s - scene.start_s;
        let keep = k + 1 == n
            || out
                .last()
                .is_none_or(|v| time - v[0] >= opts.vertex_interval_s - 1e-9);
        if !keep {
            continue;
        }
        // The last point may follow the previous kept one closely: replace rather than
        // crowd it (strictly increasing times either way).
        if k + 1 == n {
            if let Some(v) = out.last() {
                if time - v[0] < opts.vertex_interval_s / 2.0 && out.len() > 1 {
                    out.pop();
                }
            }
        }
        let h = enu_heading(
            scene.frame,
            [p.center_xy.x, p.center_xy.y, p.z],
            e,
            p.heading_rad,
        )?;
        out.push([time, e.x, e.y, e.z, h]);
    }
    Ok(out)
}

/// Slack of the duration rule, s: frame times are multiples of 1 / fps in floating point, so
/// 15 frames at 30 fps lie 0.49999999999999994 s apart from some frames on (frames 6 and 21,
/// 7 and 22, ...), and a road user seen for half a second, as `tracks_summary.csv` writes its
/// times, was left out of a scenario that keeps road users seen for half a second.
const DURATION_TOL_S: f64 = 1e-6;

/// The scenario as text.
pub fn to_string(
    trajectories: &[Trajectory],
    scene: &SceneInfo,
    opts: &XoscOptions,
) -> Result<String, ExportError> {
    let kept: Vec<(&Trajectory, Vec<[f64; 5]>)> = trajectories
        .iter()
        .filter(|t| {
            let (a, b) = (t.points.first(), t.points.last());
            a.zip(b)
                .is_some_and(|(a, b)| b.time_s - a.time_s >= opts.min_duration_s - DURATION_TOL_S)
        })
        .map(|t| vertices(t, scene, opts).map(|v| (t, v)))
        .collect::<Result<_, _>>()?;
    let g = scene.frame.enu.origin;
    let mut out = String::with_capacity(4096 + kept.len() * 8192);
    let _ = write!(
        out,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<OpenSCENARIO>
  <FileHeader revMajor="1" revMinor="2" date="2000-01-01T00:00:00" author="roadtwin {version}" description="{desc}"/>
  <ParameterDeclarations/>
  <CatalogLocations/>
  <RoadNetwork/>
  <Entities>
"#,
        version = env!("CARGO_PKG_VERSION"),
        desc = esc(&format!(
            "{}: {} road users replayed from roadside video. WorldPosition in the local ENU frame (x east, y north, z up, m) with origin lat {:.8} lon {:.8} h {:.3} (WGS 84); scene CRS {}; time 0 = scene start",
            scene.name,
            kept.len(),
            g.lat_deg,
            g.lon_deg,
            g.h_m,
            scene.frame.crs
        ))
    );
    for (t, _) in &kept {
        entity(&mut out, t);
    }
    out.push_str("  </Entities>\n  <Storyboard>\n    <Init>\n      <Actions>\n");
    for (t, v) in &kept {
        let first = v[0];
        let _ = write!(
            out,
            r#"        <Private entityRef="{name}">
          <PrivateAction>
            <TeleportAction>
              <Position>
                <WorldPosition x="{:.3}" y="{:.3}" z="{:.3}" h="{:.5}"/>
              </Position>
            </TeleportAction>
          </PrivateAction>
          <PrivateAction>
            {vis}
          </PrivateAction>
        </Private>
"#,
            first[1],
            first[2],
            first[3],
            first[4],
            name = entity_name(t),
            vis = visibility(first[0] <= 0.0)
        );
    }
    out.push_str("      </Actions>\n    </Init>\n");
    out.push_str("    <Story name=\"replay\">\n      <Act name=\"road_users\">\n");
    for (t, v) in &kept {
        let name = entity_name(t);
        let (t0, t1) = (v[0][0], v[v.len() - 1][0]);
        let _ = write!(
            out,
            r#"        <ManeuverGroup maximumExecutionCount="1" name="{name}_group">
          <Actors selectTriggeringEntities="false">
            <EntityRef entityRef="{name}"/>
          </Actors>
          <Maneuver name="{name}_replay">
            <Event name="{name}_appear" priority="parallel" maximumExecutionCount="1">
              <Action name="{name}_show">
                <PrivateAction>
                  {show}
                </PrivateAction>
              </Action>
{appear}            </Event>
            <Event name="{name}_follow" priority="parallel" maximumExecutionCount="1">
              <Action name="{name}_trajectory">
                <PrivateAction>
                  <RoutingAction>
                    <FollowTrajectoryAction>
                      <TrajectoryRef>
                        <Trajectory name="{name}_path" closed="false">
                          <ParameterDeclarations/>
                          <Shape>
                            <Polyline>
"#,
            show = visibility(true),
            appear = sim_time_trigger(&format!("{name}_appears"), t0)
        );
        for p in v {
            let _ = write!(
                out,
                r#"                              <Vertex time="{:.3}">
                                <Position>
                                  <WorldPosition x="{:.3}" y="{:.3}" z="{:.3}" h="{:.5}"/>
                                </Position>
                              </Vertex>
"#,
                p[0], p[1], p[2], p[3], p[4]
            );
        }
        let _ = write!(
            out,
            r#"                            </Polyline>
                          </Shape>
                        </Trajectory>
                      </TrajectoryRef>
                      <TimeReference>
                        <Timing domainAbsoluteRelative="absolute" scale="1" offset="0"/>
                      </TimeReference>
                      <TrajectoryFollowingMode followingMode="position"/>
                    </FollowTrajectoryAction>
                  </RoutingAction>
                </PrivateAction>
              </Action>
{follow}            </Event>
            <Event name="{name}_leave" priority="parallel" maximumExecutionCount="1">
              <Action name="{name}_hide">
                <PrivateAction>
                  {hide}
                </PrivateAction>
              </Action>
{leave}            </Event>
          </Maneuver>
        </ManeuverGroup>
"#,
            follow = sim_time_trigger(&format!("{name}_starts"), 0.0),
            hide = visibility(false),
            leave = sim_time_trigger(&format!("{name}_leaves"), t1 + 1e-3),
        );
    }
    let end = scene.end_s - scene.start_s;
    let _ = write!(
        out,
        r#"        <StartTrigger>
          <ConditionGroup>
            <Condition name="replay_starts" delay="0" conditionEdge="none">
              <ByValueCondition>
                <SimulationTimeCondition value="0" rule="greaterOrEqual"/>
              </ByValueCondition>
            </Condition>
          </ConditionGroup>
        </StartTrigger>
      </Act>
    </Story>
    <StopTrigger>
      <ConditionGroup>
        <Condition name="scene_ends" delay="0" conditionEdge="none">
          <ByValueCondition>
            <SimulationTimeCondition value="{end:.3}" rule="greaterOrEqual"/>
          </ByValueCondition>
        </Condition>
      </ConditionGroup>
    </StopTrigger>
  </Storyboard>
</OpenSCENARIO>
"#
    );
    Ok(out)
}

/// Writes `scenario.xosc` atomically; returns how many road users it holds.
pub fn write(
    path: &Path,
    trajectories: &[Trajectory],
    scene: &SceneInfo,
    opts: &XoscOptions,
) -> Result<usize, ExportError> {
    let text = to_string(trajectories, scene, opts)?;
    let n = text.matches("<ScenarioObject ").count();
    let mut f = AtomicFile::create(path)?;
    f.write_all(text.as_bytes())
        .map_err(|source| FormatError::Write {
            path: path.to_path_buf(),
            source,
        })?;
    f.commit()?;
    Ok(n)
}
