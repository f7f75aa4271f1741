//! A structural pass over a DICOM file before the parser sees it: every
//! element's declared length must fit inside what holds it (the file, the
//! item or the sequence around it), and sequences nest at most
//! `MAX_DEPTH` deep. The parser (dicom-parser) allocates and zero-fills
//! what a length field says before reading, so a 1 kB file declaring a
//! 4 GiB element would otherwise cost 4 GiB; and it recurses per nesting
//! level. Deflated data sets are inflated (bounded by the memory limit)
//! and checked the same way.

use super::{invalid, VolumeResult};
use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry, VirtualVr};
use dicom_core::{Tag, VR};
use dicom_dictionary_std::StandardDataDictionary;
use std::path::Path;

const MAX_DEPTH: usize = 32;
const UNDEFINED: u32 = 0xFFFF_FFFF;

struct Walk<'a> {
    b: &'a [u8],
    /// File offset of b[0] (reported positions are file offsets), or None
    /// for an inflated data set.
    base: Option<usize>,
    big: bool,
    path: &'a Path,
}

enum Stop {
    End,
    ItemDelimiter,
    SequenceDelimiter,
}

impl Walk<'_> {
    fn err(&self, at: usize, msg: impl std::fmt::Display) -> super::VolumeError {
        let at = match self.base {
            Some(b) => format!("at byte {}", b + at),
            None => format!("at byte {at} of the inflated data set"),
        };
        invalid(self.path, format!("malformed DICOM {at}: {msg}"))
    }
    fn u16(&self, p: usize, big: bool) -> Option<u16> {
        let s = self.b.get(p..p + 2)?;
        Some(if big {
            u16::from_be_bytes([s[0], s[1]])
        } else {
            u16::from_le_bytes([s[0], s[1]])
        })
    }
    fn u32(&self, p: usize, big: bool) -> Option<u32> {
        let s = self.b.get(p..p + 4)?;
        Some(if big {
            u32::from_be_bytes([s[0], s[1], s[2], s[3]])
        } else {
            u32::from_le_bytes([s[0], s[1], s[2], s[3]])
        })
    }

    /// Elements from `*pos` up to `end` (or a delimiter).
    fn elements(
        &self,
        pos: &mut usize,
        end: usize,
        depth: usize,
        explicit: bool,
    ) -> VolumeResult<Stop> {
        if depth > MAX_DEPTH {
            return Err(self.err(*pos, format!("sequences nested deeper than {MAX_DEPTH}")));
        }
        while *pos < end {
            let at = *pos;
            let short = || self.err(at, "truncated element header");
            let group = self.u16(at, self.big).ok_or_else(short)?;
            let elem = self.u16(at + 2, self.big).ok_or_else(short)?;
            let tag = Tag(group, elem);
            if group == 0xFFFE {
                // Delimiters (and stray items) carry a 4-byte length.
                *pos = at + 8;
                if *pos > end {
                    return Err(short());
                }
                return match elem {
                    0xE00D => Ok(Stop::ItemDelimiter),
                    0xE0DD => Ok(Stop::SequenceDelimiter),
                    _ => Err(self.err(at, "an item outside a sequence")),
                };
            }
            let (vr, len, value) = if explicit {
                let v = self.b.get(at + 4..at + 6).ok_or_else(short)?;
                // Unknown VRs are UN to the parser (so an undefined
                // length holds implicit VR).
                let vr = std::str::from_utf8(v)
                    .ok()
                    .and_then(|s| s.parse::<VR>().ok())
                    .or(Some(VR::UN));
                if long_vr(v) {
                    (vr, self.u32(at + 8, self.big).ok_or_else(short)?, at + 12)
                } else {
                    (
                        vr,
                        self.u16(at + 6, self.big).ok_or_else(short)? as u32,
                        at + 8,
                    )
                }
            } else {
                let vr = match StandardDataDictionary.by_tag(tag).map(|e| e.vr()) {
                    Some(VirtualVr::Exact(vr)) => Some(vr),
                    _ => None,
                };
                (vr, self.u32(at + 4, self.big).ok_or_else(short)?, at + 8)
            };
            let pixel = tag == Tag(0x7FE0, 0x0010);
            if len == UNDEFINED {
                // A sequence (SQ, UN, or implicit VR), or encapsulated pixel
                // data: items up to a sequence delimiter. A UN of undefined
                // length holds implicit VR little endian (PS3.5 6.2.2).
                *pos = value;
                let inner = explicit && vr != Some(VR::UN);
                self.items(pos, end, depth + 1, pixel, inner)?;
                continue;
            }
            let stop = value
                .checked_add(len as usize)
                .filter(|&s| s <= end)
                .ok_or_else(|| {
                    self.err(
                        at,
                        format!(
                            "element ({group:04X},{elem:04X}) declares {len} bytes, more than the {} left",
                            end.saturating_sub(value)
                        ),
                    )
                })?;
            // Binary numbers of a fixed size: a length that is not a
            // multiple of it desynchronizes the parser (it reads whole
            // values only and takes the rest as the next element).
            let size = match vr {
                Some(VR::FD | VR::OD | VR::SV | VR::UV | VR::OV) => 8,
                Some(VR::FL | VR::OF | VR::SL | VR::UL | VR::OL | VR::AT) => 4,
                Some(VR::SS | VR::US | VR::OW) => 2,
                _ => 1,
            };
            if len % size != 0 {
                return Err(self.err(
                    at,
                    format!(
                        "element ({group:04X},{elem:04X}) declares {len} bytes, not a multiple of its {size}-byte values"
                    ),
                ));
            }
            if vr == Some(VR::SQ) && len > 0 {
                let mut p = value;
                self.items(&mut p, stop, depth + 1, false, explicit)?;
            }
            *pos = stop;
        }
        Ok(Stop::End)
    }

    /// Items of a sequence from `*pos`: up to a sequence delimiter, or to
    /// `end` for a sequence of defined length.
    fn items(
        &self,
        pos: &mut usize,
        end: usize,
        depth: usize,
        fragments: bool,
        explicit: bool,
    ) -> VolumeResult<()> {
        if depth > MAX_DEPTH {
            return Err(self.err(*pos, format!("sequences nested deeper than {MAX_DEPTH}")));
        }
        // Item tags are always little endian in LE syntaxes, big in BE.
        while *pos < end {
            let at = *pos;
            let short = || self.err(at, "truncated item header");
            let group = self.u16(at, self.big).ok_or_else(short)?;
            let elem = self.u16(at + 2, self.big).ok_or_else(short)?;
            let len = self.u32(at + 4, self.big).ok_or_else(short)?;
            *pos = at + 8;
            match (group, elem) {
                (0xFFFE, 0xE0DD) => return Ok(()),
                (0xFFFE, 0xE000) if len == UNDEFINED && !fragments => {
                    match self.elements(pos, end, depth + 1, explicit)? {
                        Stop::ItemDelimiter => {}
                        // The file ends inside the item: the parser
                        // takes the end as the delimiters (as do other
                        // readers), and nothing is left to check.
                        Stop::End if end == self.b.len() => return Ok(()),
                        Stop::End => return Err(self.err(at, "an item without its delimiter")),
                        Stop::SequenceDelimiter => return Ok(()),
                    }
                }
                (0xFFFE, 0xE000) => {
                    let stop = pos
                        .checked_add(len as usize)
                        .filter(|&s| s <= end && len != UNDEFINED)
                        .ok_or_else(|| {
                            self.err(
                                at,
                                format!(
                                    "an item declares {len} bytes, more than the {} left",
                                    end.saturating_sub(*pos)
                                ),
                            )
                        })?;
                    if !fragments {
                        let mut p = *pos;
                        if let Stop::SequenceDelimiter =
                            self.elements(&mut p, stop, depth + 1, explicit)?
                        {
                            return Err(self.err(p, "a sequence delimiter inside an item"));
                        }
                    }
                    *pos = stop;
                }
                _ => {
                    return Err(self.err(
                        at,
                        format!("({group:04X},{elem:04X}) where a sequence item should be"),
                    ))
                }
            }
        }
        // The end of a defined-length sequence, or of the file (taken as
        // the missing delimiters).
        Ok(())
    }
}

/// Explicit VRs with a 2-byte reserved field and a 4-byte length: all but
/// the 21 with a 16-bit length (PS3.5 7.1.2), unknown VRs included (the
/// parser reads those as UN, whose length is 32-bit).
fn long_vr(v: &[u8]) -> bool {
    !matches!(
        v,
        b"AE"
            | b"AS"
            | b"AT"
            | b"CS"
            | b"DA"
            | b"DS"
            | b"DT"
            | b"FL"
            | b"FD"
            | b"IS"
            | b"LO"
            | b"LT"
            | b"PN"
            | b"SH"
            | b"SL"
            | b"SS"
            | b"ST"
            | b"TM"
            | b"UI"
            | b"UL"
            | b"US"
    )
}

/// Checks a whole DICOM file held in `b` (preamble, `DICM`, meta group,
/// data set).
pub fn check(path: &Path, b: &[u8]) -> VolumeResult<()> {
    if b.len() < 132 || &b[128..132] != b"DICM" {
        return Err(invalid(
            path,
            "not a DICOM file (no DICM magic after the 128-byte preamble)",
        ));
    }
    // The meta group: explicit VR little endian, group 0002.
    let meta = Walk {
        b,
        base: Some(0),
        big: false,
        path,
    };
    // The parser reads (0002,0000) first, then elements of any group until
    // the bytes read reach its value; the data set starts there.
    let mut pos = 132;
    let mut ts = String::new();
    let short = |at: usize| meta.err(at, "truncated meta group");
    if meta.u16(132, false) != Some(0x0002)
        || meta.u16(134, false) != Some(0x0000)
        || b.get(136..138) != Some(b"UL")
        || meta.u16(138, false) != Some(4)
    {
        return Err(meta.err(
            132,
            "the meta group does not start with its group length (0002,0000) UL",
        ));
    }
    let group_length = meta.u32(140, false).ok_or_else(|| short(140))? as usize;
    pos += 12;
    let meta_start = pos;
    while pos - meta_start < group_length {
        let at = pos;
        let group = meta.u16(at, false).ok_or_else(|| short(at))?;
        let elem = meta.u16(at + 2, false).ok_or_else(|| short(at))?;
        let v = b.get(at + 4..at + 6).ok_or_else(|| short(at))?;
        let (len, value) = if long_vr(v) {
            let l = meta.u32(at + 8, false);
            (l.ok_or_else(|| short(at))? as usize, at + 12)
        } else {
            let l = meta.u16(at + 6, false);
            (l.ok_or_else(|| short(at))? as usize, at + 8)
        };
        let stop = value.checked_add(len).filter(|&s| s <= b.len()).ok_or_else(|| {
            meta.err(
                at,
                format!("meta element ({group:04X},{elem:04X}) declares {len} bytes, past the end of the file"),
            )
        })?;
        if (group, elem) == (0x0002, 0x0010) {
            ts = String::from_utf8_lossy(&b[value..stop])
                .trim_end_matches(['\0', ' '])
                .to_string();
        }
        pos = stop;
    }
    let deflated = ts == "1.2.840.10008.1.2.1.99";
    let inflated;
    let body: &[u8] = if deflated {
        use std::io::Read;
        let limit = super::memory_limit_bytes();
        let mut out = Vec::new();
        flate2::read::DeflateDecoder::new(&b[pos..])
            .take(limit + 1)
            .read_to_end(&mut out)
            .map_err(|e| invalid(path, format!("deflated data set cannot be inflated: {e}")))?;
        if out.len() as u64 > limit {
            return Err(invalid(
                path,
                format!("deflated data set inflates past the memory limit of {limit} bytes"),
            ));
        }
        inflated = out;
        &inflated
    } else {
        &b[pos..]
    };
    let w = Walk {
        b: body,
        base: (!deflated).then_some(pos),
        big: ts == "1.2.840.10008.1.2.2",
        path,
    };
    let mut p = 0;
    match w.elements(&mut p, body.len(), 0, ts != "1.2.840.10008.1.2")? {
        Stop::End => Ok(()),
        _ => Err(w.err(p, "a delimiter outside any sequence")),
    }
}
