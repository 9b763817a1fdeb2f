//! The illumination pass on Vulkan (`kernels/illumination.comp`): made on the first frame that
//! asks for global illumination, rerun only when its inputs (`IllumKey`) change.

use std::sync::Arc;

use super::illumination::{IllumKey, IllumParams};
use super::RenderError;
use crate::gpu::{
    grown, read_buffer, stage, Buffer, BufferUsage, Commands, ComputePipeline, Device,
    PipelineDesc, TexelFormat, Timeline, TimestampPool,
};
use crate::kernels::Kernel;
use crate::volume::{DeviceVolume, MAX_CHUNKS};

pub struct IlluminationPass {
    device: Arc<Device>,
    pipeline: ComputePipeline,
    table: Buffer,
    params: Buffer,
    staging: Buffer,
    illum: Option<Buffer>,
    key: Option<IllumKey>,
    runs: u32,
    commands: Commands,
    timeline: Timeline,
    stamps: TimestampPool,
}

impl IlluminationPass {
    pub fn new(device: &Arc<Device>, volume: &DeviceVolume) -> Result<Self, RenderError> {
        let pipeline = ComputePipeline::new(
            device,
            &PipelineDesc {
                kernel: Kernel::Illumination,
                bindings: MAX_CHUNKS as u32 + 3,
                texels: {
                    let mut t = crate::volume::volume_texels();
                    t.push((MAX_CHUNKS as u32, TexelFormat::Rgba32Ui));
                    t
                },
                spec: crate::volume::volume_spec(volume.layout.chunks, volume.quads),
            },
        )?;
        let table_bytes = (super::tf::TABLE_LEN * 16) as u64;
        let params_bytes = std::mem::size_of::<IllumParams>() as u64;
        Ok(IlluminationPass {
            device: device.clone(),
            pipeline,
            table: Buffer::new(device, "illumination tf", table_bytes, BufferUsage::Storage)?,
            params: Buffer::new(
                device,
                "illumination params",
                params_bytes,
                BufferUsage::Storage,
            )?,
            staging: Buffer::new(
                device,
                "illumination staging",
                table_bytes + params_bytes,
                BufferUsage::Upload,
            )?,
            illum: None,
            key: None,
            runs: 0,
            commands: Commands::new(device)?,
            timeline: Timeline::new(device)?,
            stamps: TimestampPool::new(device, 2)?,
        })
    }

    /// Times the illumination volume has been computed.
    pub fn runs(&self) -> u32 {
        self.runs
    }

    /// The illumination volume of the last `update`.
    pub fn buffer(&self) -> Option<&Buffer> {
        self.illum.as_ref()
    }

    /// Makes the illumination volume of `key` current; returns the device ms it took (0 when
    /// the current one already matches).
    pub fn update(&mut self, volume: &DeviceVolume, key: IllumKey) -> Result<f64, RenderError> {
        if self.key.as_ref() == Some(&key) {
            return Ok(0.0);
        }
        let points = key.params.grid().points() as u64;
        grown(
            &mut self.illum,
            &self.device,
            "illumination volume",
            points * 4,
            BufferUsage::Storage,
        )?;
        let staged = stage(
            &mut self.staging,
            bytemuck::cast_slice(&key.table),
            bytemuck::bytes_of(&key.params),
        )?;
        let illum = self.illum.as_ref().unwrap();
        let mut bindings = crate::volume::volume_bindings(&volume.chunks);
        bindings.extend([&self.table, &self.params, illum]);
        let cmds = self.commands.begin()?;
        cmds.reset_timestamps(&self.stamps);
        staged
            .copy_into(cmds, &self.staging, &self.table, &self.params)
            .barrier()
            .timestamp(&self.stamps, 0)
            .dispatch(
                &self.pipeline,
                &bindings,
                &[],
                [(points as u32).div_ceil(64), 1, 1],
            )?
            .barrier()
            .timestamp(&self.stamps, 1);
        self.commands.submit_and_wait(&mut self.timeline)?;
        let t = self.stamps.read_ns(2)?;
        self.key = Some(key);
        self.runs += 1;
        Ok((t[1] - t[0]) / 1e6)
    }

    /// The current illumination volume, read back (for tests against the reference).
    pub fn read(&self) -> Result<Vec<u32>, RenderError> {
        let (Some(buffer), Some(key)) = (&self.illum, &self.key) else {
            return Ok(Vec::new());
        };
        let bytes = read_buffer(&self.device, buffer)?;
        let n = key.params.grid().points();
        Ok(bytemuck::cast_slice::<u8, u32>(&bytes)[..n].to_vec())
    }
}
