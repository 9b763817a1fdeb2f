//! The frame loop: per camera pose, the 4 corners are ray cast and the 32 inner views
//! synthesised, with frame N+1's rendering submitted while frame N's synthesis runs. Stages are
//! ordered by timeline semaphores only: the synthesis of frame N waits on the device for the
//! render of frame N (no host wait between them), and the host waits only when a slot's
//! buffers are reused two frames later. Serial mode waits for each frame before the next.
//!
//! Two slots (ray caster and network each), so frame N+1 never writes what frame N still reads.
//! On a device with one queue (lavapipe) the submissions still run one after another; the loop
//! removes the host's round trips between stages, not the stages' own cost.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::gpu::{Device, Timeline};
use crate::net::{GpuNet, Graph, NetError, Precision, Weights};
use crate::render::{GpuRaycaster, MarchSettings, RenderError, Rig, TransferFunction, CORNERS};
use crate::volume::Volume;

/// Errors of the frame loop.
#[derive(Debug, thiserror::Error)]
pub enum TimelineError {
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}

/// A camera pose of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    pub azimuth_deg: f32,
    pub elevation_deg: f32,
    pub distance_mm: f32,
}

/// One stage of one frame on the device, ms from the loop's first stage.
#[derive(Debug, Clone, Serialize)]
pub struct StageSpan {
    pub frame: usize,
    pub stage: &'static str,
    pub start_ms: f64,
    pub end_ms: f64,
}

/// What a run of the loop measured.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    pub frames: usize,
    pub pipelined: bool,
    pub wall_ms: f64,
    pub frames_per_second: f64,
    pub spans: Vec<StageSpan>,
}

/// Every frame's raw network output [128, H, W], in frame order.
pub type Frames = Vec<Vec<f32>>;

struct Slot {
    raycaster: GpuRaycaster,
    net: GpuNet,
    /// (frame, render value, synthesis value) of the frame in flight in this slot.
    in_flight: Option<(usize, u64, u64)>,
}

/// The loop over one volume, rig, scene settings and network.
pub struct FrameLoop {
    slots: Vec<Slot>,
    rendered: Timeline,
    synthesised: Timeline,
    /// Test knob: read a frame's output without waiting for its synthesis (wrong on purpose).
    skip_output_wait: bool,
}

impl FrameLoop {
    pub fn new(
        device: &Arc<Device>,
        volume: &Volume,
        weights: &Weights,
        rig: &Rig,
        precision: Precision,
        rvi: Option<&[f32]>,
    ) -> Result<Self, TimelineError> {
        let graph = Graph::new(
            weights.model,
            rig.height as usize,
            rig.width as usize,
            weights.rvi_count,
        )
        .map_err(NetError::Invalid)?;
        let mut slots = Vec::new();
        for _ in 0..2 {
            let mut net = GpuNet::new(device, graph.clone(), weights, precision)?;
            if let Some(r) = rvi {
                net.set_rvi(r)?;
            }
            slots.push(Slot {
                raycaster: GpuRaycaster::new(device, volume, None)?,
                net,
                in_flight: None,
            });
        }
        Ok(FrameLoop {
            slots,
            rendered: Timeline::new(device)?,
            synthesised: Timeline::new(device)?,
            skip_output_wait: false,
        })
    }

    /// For the ordering test only: read outputs without waiting for their synthesis.
    pub fn skip_output_wait_for_test(&mut self, skip: bool) {
        self.skip_output_wait = skip;
    }

    /// Waits for the frame in `slot`, reads its output into `outputs` (when kept) and its
    /// stage times into `spans`.
    fn retire(
        &mut self,
        slot: usize,
        outputs: &mut Option<Frames>,
        spans: &mut Vec<(usize, &'static str, f64, f64)>,
    ) -> Result<(), TimelineError> {
        let Some((frame, _, synth)) = self.slots[slot].in_flight.take() else {
            return Ok(());
        };
        if !self.skip_output_wait {
            self.synthesised.wait(synth)?;
            let s = &self.slots[slot];
            let (r0, r1) = s.raycaster.last_span_ns()?;
            let (n0, n1) = s.net.last_span_ns()?;
            spans.push((frame, "render corners", r0, r1));
            spans.push((frame, "synthesis", n0, n1));
        }
        let s = &self.slots[slot];
        if let Some(out) = outputs {
            if out.len() <= frame {
                out.resize(frame + 1, Vec::new());
            }
            out[frame] = s.net.read_output()?;
        }
        Ok(())
    }

    /// Runs the loop over `poses`; with `keep_outputs`, also returns every frame's raw network
    /// output [128, H, W].
    pub fn run(
        &mut self,
        rig: &Rig,
        march: &MarchSettings,
        tf: &TransferFunction,
        poses: &[Pose],
        pipelined: bool,
        keep_outputs: bool,
    ) -> Result<(LoopReport, Option<Frames>), TimelineError> {
        let mut outputs = keep_outputs.then(Vec::new);
        let mut spans = Vec::new();
        let start = Instant::now();
        for (frame, pose) in poses.iter().enumerate() {
            let slot = frame % self.slots.len();
            // The slot's buffers are free once its previous frame is done.
            self.retire(slot, &mut outputs, &mut spans)?;
            let mut r = rig.clone();
            r.azimuth_deg = pose.azimuth_deg;
            r.elevation_deg = pose.elevation_deg;
            r.distance = pose.distance_mm;
            let s = &mut self.slots[slot];
            let rendered = s
                .raycaster
                .submit_views(&r, &CORNERS, march, tf, &mut self.rendered)?;
            let views = s
                .raycaster
                .output()
                .ok_or_else(|| RenderError::Invalid("no ray-cast output".into()))?;
            // On one queue submission order would do; the semaphore is what orders the two
            // stages where they run on different queues, and the only ordering the ray
            // caster's commands leave (they end without a barrier).
            let synth = s.net.submit_from_views(
                views,
                &[(&self.rendered, rendered)],
                &mut self.synthesised,
            )?;
            s.in_flight = Some((frame, rendered, synth));
            if !pipelined {
                self.retire(slot, &mut outputs, &mut spans)?;
            }
        }
        for slot in 0..self.slots.len() {
            self.retire(slot, &mut outputs, &mut spans)?;
        }
        // Nothing may still run when the loop returns (its buffers may be dropped next).
        self.synthesised.wait(self.synthesised.last_value())?;
        let wall_ms = start.elapsed().as_secs_f64() * 1e3;
        let t0 = spans.iter().map(|s| s.2).fold(f64::INFINITY, f64::min);
        let mut spans: Vec<StageSpan> = spans
            .into_iter()
            .map(|(frame, stage, a, b)| StageSpan {
                frame,
                stage,
                start_ms: (a - t0) / 1e6,
                end_ms: (b - t0) / 1e6,
            })
            .collect();
        spans.sort_by(|a, b| a.start_ms.total_cmp(&b.start_ms));
        Ok((
            LoopReport {
                frames: poses.len(),
                pipelined,
                wall_ms,
                frames_per_second: poses.len() as f64 / (wall_ms / 1e3),
                spans,
            },
            outputs,
        ))
    }
}

/// A Chrome/Perfetto trace of a loop's stages: one track per stage.
pub fn trace_json(report: &LoopReport) -> serde_json::Value {
    let events: Vec<serde_json::Value> = report
        .spans
        .iter()
        .map(|s| {
            serde_json::json!({
                "name": format!("{} {}", s.stage, s.frame), "cat": s.stage, "ph": "X",
                "pid": 0, "tid": if s.stage == "synthesis" { 1 } else { 0 },
                "ts": s.start_ms * 1e3, "dur": (s.end_ms - s.start_ms) * 1e3,
            })
        })
        .collect();
    serde_json::json!({ "traceEvents": events, "displayTimeUnit": "ms" })
}
