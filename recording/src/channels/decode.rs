//! What replay reads back of the channels it wrote: a `/control_state` message's sim
//! time and tracking flag, without a protobuf library.

/// Reads back what replay needs of a `/control_state` message: (t_s, tracking).
/// Protobuf leaves out fields at their defaults (0, false), so a missing field is that
/// default.
pub fn control_state_time_and_tracking(payload: &[u8]) -> Option<(f64, bool)> {
    let (mut t_s, mut tracking) = (0.0, false);
    let mut b = payload;
    while !b.is_empty() {
        let key = varint(&mut b)?;
        match (key >> 3, key & 7) {
            (STATE_T_S, 1) => t_s = f64::from_le_bytes(b.get(..8)?.try_into().ok()?),
            (STATE_TRACKING, 0) => tracking = varint(&mut { b })? != 0,
            _ => {}
        }
        // Skip the value, whatever it is.
        match key & 7 {
            0 => {
                varint(&mut b)?;
            }
            1 => b = b.get(8..)?,
            2 => {
                let len = usize::try_from(varint(&mut b)?).ok()?;
                b = b.get(len..)?;
            }
            5 => b = b.get(4..)?,
            _ => return None,
        }
    }
    Some((t_s, tracking))
}

/// Field numbers of [`ControlState`], in declaration order as the derive numbers them.
const STATE_T_S: u64 = 1;
const STATE_TRACKING: u64 = 12;

fn varint(b: &mut &[u8]) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let (&byte, rest) = b.split_first()?;
        *b = rest;
        v |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}
