//! A transfer-function table and a parameter block written into host-visible staging memory,
//! then copied into their device buffers at the start of a command buffer (the ray caster and
//! the illumination pass both upload their inputs this way).

use super::RenderError;
use crate::gpu::{Buffer, Commands};

/// What `stage` wrote: the byte lengths of the two parts.
pub(crate) struct Staged {
    table: u64,
    params: u64,
}

/// Writes `table` and then `params` at the start of `staging`.
pub(crate) fn stage(
    staging: &mut Buffer,
    table: &[u8],
    params: &[u8],
) -> Result<Staged, RenderError> {
    let map = staging
        .mapped_mut()
        .ok_or_else(|| RenderError::Invalid("staging memory is not host-visible".into()))?;
    map[..table.len()].copy_from_slice(table);
    map[table.len()..table.len() + params.len()].copy_from_slice(params);
    Ok(Staged {
        table: table.len() as u64,
        params: params.len() as u64,
    })
}

impl Staged {
    /// Records the copies into the table and parameter buffers.
    pub(crate) fn copy_into<'c>(
        &self,
        cmds: &'c mut Commands,
        staging: &Buffer,
        table: &Buffer,
        params: &Buffer,
    ) -> &'c mut Commands {
        cmds.copy(staging, 0, table, 0, self.table).copy(
            staging,
            self.table,
            params,
            0,
            self.params,
        )
    }
}
