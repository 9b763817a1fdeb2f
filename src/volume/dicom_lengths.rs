//! A walk over a DICOM file's element headers before dicom-rs parses it: every defined length
//! must fit in the bytes left, so no element can make the parser reserve more than the file
//! holds. Nested sequences and items of undefined length are walked too; deflated data sets are
//! left to the parser (their lengths are of the inflated stream).

/// Transfer syntaxes whose data set is implicit VR little endian, explicit big endian, deflated.
const IMPLICIT_LE: &str = "1.2.840.10008.1.2";
const EXPLICIT_BE: &str = "1.2.840.10008.1.2.2";
const DEFLATED: &str = "1.2.840.10008.1.2.1.99";

const UNDEFINED: u32 = 0xFFFF_FFFF;

#[derive(Clone, Copy)]
struct Encoding {
    explicit: bool,
    big: bool,
}

struct Walker<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Walker<'_> {
    fn u16(&self, at: usize, big: bool) -> Result<u16, String> {
        let b = self
            .bytes
            .get(at..at + 2)
            .ok_or_else(|| format!("the file ends inside an element header at byte {at}"))?;
        Ok(if big {
            u16::from_be_bytes([b[0], b[1]])
        } else {
            u16::from_le_bytes([b[0], b[1]])
        })
    }

    fn u32(&self, at: usize, big: bool) -> Result<u32, String> {
        let b = self
            .bytes
            .get(at..at + 4)
            .ok_or_else(|| format!("the file ends inside an element header at byte {at}"))?;
        let a = [b[0], b[1], b[2], b[3]];
        Ok(if big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        })
    }

    /// One element header: (group, element, length, whether its value holds items).
    fn header(&mut self, enc: Encoding) -> Result<(u16, u16, u32, bool), String> {
        let at = self.at;
        let group = self.u16(at, enc.big)?;
        let element = self.u16(at + 2, enc.big)?;
        // Item and delimitation tags are always implicit: tag then a 4-byte length.
        if group == 0xFFFE || !enc.explicit {
            let len = self.u32(at + 4, enc.big)?;
            self.at = at + 8;
            return Ok((group, element, len, len == UNDEFINED));
        }
        let vr = self
            .bytes
            .get(at + 4..at + 6)
            .ok_or_else(|| format!("the file ends inside an element header at byte {at}"))?;
        let long = matches!(
            vr,
            b"OB"
                | b"OD"
                | b"OF"
                | b"OL"
                | b"OV"
                | b"OW"
                | b"SQ"
                | b"SV"
                | b"UC"
                | b"UN"
                | b"UR"
                | b"UT"
                | b"UV"
        );
        let sequence = vr == b"SQ";
        if long {
            let len = self.u32(at + 8, enc.big)?;
            self.at = at + 12;
            Ok((group, element, len, sequence || len == UNDEFINED))
        } else {
            let len = u32::from(self.u16(at + 6, enc.big)?);
            self.at = at + 8;
            Ok((group, element, len, false))
        }
    }

    fn skip(&mut self, len: u32, what: &str) -> Result<(), String> {
        let left = self.bytes.len() - self.at;
        if len as usize > left {
            return Err(format!(
                "{what} at byte {} declares {len} bytes, the file holds {left} more",
                self.at
            ));
        }
        self.at += len as usize;
        Ok(())
    }

    /// Elements until the end, or until the delimitation tag `until` (item or sequence end).
    fn elements(&mut self, enc: Encoding, until: Option<u16>, depth: u32) -> Result<(), String> {
        if depth > 64 {
            return Err("sequences nested more than 64 deep".into());
        }
        while self.at < self.bytes.len() {
            let (group, element, len, nested) = self.header(enc)?;
            if group == 0xFFFE {
                match element {
                    0xE00D | 0xE0DD if Some(element) == until => return Ok(()),
                    0xE000 if until == Some(0xE0DD) => {
                        if len == UNDEFINED {
                            self.elements(enc, Some(0xE00D), depth + 1)?;
                        } else {
                            self.skip(len, "an item")?;
                        }
                        continue;
                    }
                    _ => return Err(format!("a misplaced item tag at byte {}", self.at - 8)),
                }
            }
            if len == UNDEFINED {
                if !nested {
                    return Err(format!(
                        "element ({group:04X},{element:04X}) has an undefined length but is not a sequence"
                    ));
                }
                self.elements(enc, Some(0xE0DD), depth + 1)?;
            } else {
                self.skip(len, &format!("element ({group:04X},{element:04X})"))?;
            }
        }
        match until {
            None => Ok(()),
            Some(_) => Err("the file ends inside a sequence".into()),
        }
    }
}

/// Checks `bytes` (a whole file with its 128-byte preamble and `DICM`).
pub(super) fn check(bytes: &[u8]) -> Result<(), String> {
    let mut w = Walker { bytes, at: 132 };
    let meta = Encoding {
        explicit: true,
        big: false,
    };
    let mut syntax = String::new();
    // The file meta group (0002) is explicit VR little endian.
    while w.at < bytes.len() && w.u16(w.at, false)? == 0x0002 {
        let start = w.at;
        let (_, element, len, _) = w.header(meta)?;
        if len == UNDEFINED {
            return Err("a file meta element has an undefined length".into());
        }
        let value_at = w.at;
        w.skip(len, "a file meta element")?;
        if element == 0x0010 {
            syntax = String::from_utf8_lossy(&bytes[value_at..w.at])
                .trim_end_matches(['\0', ' '])
                .to_string();
        }
        debug_assert!(w.at > start);
    }
    if syntax == DEFLATED {
        return Ok(());
    }
    let enc = Encoding {
        explicit: syntax != IMPLICIT_LE,
        big: syntax == EXPLICIT_BE,
    };
    w.elements(enc, None, 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn element(out: &mut Vec<u8>, group: u16, element: u16, vr: &[u8], value: &[u8]) {
        out.extend(group.to_le_bytes());
        out.extend(element.to_le_bytes());
        out.extend(vr);
        if vr == b"SQ" || vr == b"OB" || vr == b"OW" {
            out.extend([0, 0]);
            out.extend((value.len() as u32).to_le_bytes());
        } else {
            out.extend((value.len() as u16).to_le_bytes());
        }
        out.extend(value);
    }

    /// A file with a sequence of undefined length holding one item of undefined length.
    fn file(item_value_len: u16) -> Vec<u8> {
        let mut f = vec![0u8; 128];
        f.extend(b"DICM");
        element(&mut f, 0x0002, 0x0010, b"UI", b"1.2.840.10008.1.2.1\0");
        f.extend([0x08, 0x00, 0x40, 0x11]);
        f.extend(b"SQ\0\0");
        f.extend(UNDEFINED.to_le_bytes());
        f.extend([0xFE, 0xFF, 0x00, 0xE0]);
        f.extend(UNDEFINED.to_le_bytes());
        f.extend([0x08, 0x00, 0x50, 0x11]);
        f.extend(b"UI");
        f.extend(item_value_len.to_le_bytes());
        f.extend(b"1.2\0");
        f.extend([0xFE, 0xFF, 0x0D, 0xE0, 0, 0, 0, 0]);
        f.extend([0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0]);
        element(&mut f, 0x7FE0, 0x0010, b"OW", &[1, 2, 3, 4]);
        f
    }

    #[test]
    fn nested_sequences_are_walked() {
        check(&file(4)).unwrap();
        // A length inside the item that runs past the file.
        let e = check(&file(4000)).unwrap_err();
        assert!(e.contains("declares 4000 bytes"), "{e}");
        // The pixel data claiming 2 GB.
        let mut f = file(4);
        let n = f.len();
        f[n - 8..n - 4].copy_from_slice(&0x7FFF_FFF0u32.to_le_bytes());
        assert!(check(&f).unwrap_err().contains("(7FE0,0010)"));
        // Cut inside the sequence.
        let f = file(4);
        assert!(check(&f[..f.len() - 30]).is_err());
    }
}
