//! Two inputs of a dispatch (a table and a parameter block, taps and weights) written into
//! host-visible staging memory, then copied into their device buffers at the start of a command
//! buffer: one submission instead of an upload each.

use super::{Buffer, Commands, GpuError};

/// What `stage` wrote: the byte lengths of the two parts.
pub(crate) struct Staged {
    first: u64,
    second: u64,
}

/// Writes `first` and then `second` at the start of `staging`.
pub(crate) fn stage(staging: &mut Buffer, first: &[u8], second: &[u8]) -> Result<Staged, GpuError> {
    let map = staging
        .mapped_mut()
        .ok_or_else(|| GpuError::Memory("staging memory is not host-visible".into()))?;
    map[..first.len()].copy_from_slice(first);
    map[first.len()..first.len() + second.len()].copy_from_slice(second);
    Ok(Staged {
        first: first.len() as u64,
        second: second.len() as u64,
    })
}

impl Staged {
    /// Records the copies of the two parts into `first` and `second`.
    pub(crate) fn copy_into<'c>(
        &self,
        cmds: &'c mut Commands,
        staging: &Buffer,
        first: &Buffer,
        second: &Buffer,
    ) -> &'c mut Commands {
        cmds.copy(staging, 0, first, 0, self.first).copy(
            staging,
            self.first,
            second,
            0,
            self.second,
        )
    }
}
