//! Pairing a camera's RGB and NIR files by name: equal stems, or stems equal once the prefix or
//! suffix that tells the two apart (`_rgb` / `_nir`, `RGB_` / `NIR_`) is taken off.
//!
//! Written by hand: the rule is ours (which affixes count, what the frame is called) and short.

use std::collections::HashMap;
use std::path::PathBuf;

/// An image file of an input folder: its stem and path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ImageFile {
    pub stem: String,
    pub path: PathBuf,
}

/// What [`pair`] made of two folders.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Pairs {
    /// `(frame name, rgb, nir)` in the RGB files' order.
    pub pairs: Vec<(String, PathBuf, PathBuf)>,
    /// RGB files without a NIR partner.
    pub rgb_only: Vec<PathBuf>,
    /// NIR files without an RGB partner.
    pub nir_only: Vec<PathBuf>,
}

/// Pairs `rgb` with `nir` files (both in natural order, stems unique within each side).
///
/// Tries equal stems, then stems with the longest digit-free prefix and suffix common to each
/// side taken off, and keeps whichever pairs more files. The frame is named after the RGB stem
/// without the part of the affix that differs from the NIR side's (`IMG_0001_rgb` and
/// `IMG_0001_nir` make frame `IMG_0001`). One file on each side is one pair, whatever the names.
pub fn pair(rgb: &[ImageFile], nir: &[ImageFile]) -> Pairs {
    if let ([one_rgb], [one_nir]) = (rgb, nir) {
        let frame = one_pair_name(&one_rgb.stem, &one_nir.stem);
        return Pairs {
            pairs: vec![(frame, one_rgb.path.clone(), one_nir.path.clone())],
            ..Pairs::default()
        };
    }
    let exact = pair_by(rgb, nir, &Affixes::default(), &Affixes::default());
    let rgb_affixes = Affixes::of(rgb);
    let nir_affixes = Affixes::of(nir);
    let stripped = pair_by(rgb, nir, &rgb_affixes, &nir_affixes);
    if stripped.pairs.len() > exact.pairs.len() {
        stripped
    } else {
        exact
    }
}

/// The frame of a folder pair holding one file each: the two stems without the digit-free part
/// that differs between them (`IMG_0000_rgb` and `IMG_0000_nir` are frame `IMG_0000`, as they
/// would be among many), else the RGB stem.
fn one_pair_name(rgb: &str, nir: &str) -> String {
    let prefix = common_prefix(rgb, nir);
    let (rgb_rest, nir_rest) = (
        rgb.get(prefix.len()..).unwrap_or(""),
        nir.get(prefix.len()..).unwrap_or(""),
    );
    let suffix = common_suffix(rgb_rest, nir_rest);
    let differs = |rest: &str| {
        rest.get(..rest.len() - suffix.len())
            .unwrap_or("")
            .chars()
            .any(|c| c.is_ascii_digit())
    };
    if differs(rgb_rest) || differs(nir_rest) {
        return rgb.to_owned();
    }
    let joined = format!("{prefix}{suffix}");
    let trimmed = joined.trim_matches(|c: char| matches!(c, '_' | '-' | '.' | ' '));
    if trimmed.is_empty() {
        rgb.to_owned()
    } else {
        trimmed.to_owned()
    }
}

/// The prefix and suffix taken off one side's stems.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
struct Affixes {
    prefix: String,
    suffix: String,
}

impl Affixes {
    /// The longest prefix and suffix without digits that all `files` share, leaving at least one
    /// character of the shortest stem.
    fn of(files: &[ImageFile]) -> Self {
        let Some(first) = files.first() else {
            return Self::default();
        };
        let mut prefix: &str = &first.stem;
        let mut suffix: &str = &first.stem;
        for f in files {
            prefix = common_prefix(prefix, &f.stem);
            suffix = common_suffix(suffix, &f.stem);
        }
        let prefix = prefix
            .find(|c: char| c.is_ascii_digit())
            .map_or(prefix, |i| prefix.get(..i).unwrap_or(""));
        let suffix = suffix
            .rfind(|c: char| c.is_ascii_digit())
            .map_or(suffix, |i| suffix.get(i + 1..).unwrap_or(""));
        let shortest = files.iter().map(|f| f.stem.len()).min().unwrap_or(0);
        if prefix.len() + suffix.len() >= shortest {
            return Self::default();
        }
        Self {
            prefix: prefix.to_owned(),
            suffix: suffix.to_owned(),
        }
    }

    fn key<'a>(&self, stem: &'a str) -> &'a str {
        let s = stem.strip_prefix(self.prefix.as_str()).unwrap_or(stem);
        s.strip_suffix(self.suffix.as_str()).unwrap_or(s)
    }
}

fn common_prefix<'a>(a: &'a str, b: &str) -> &'a str {
    let n = a
        .char_indices()
        .zip(b.chars())
        .find(|((_, x), y)| x != y)
        .map_or_else(|| a.len().min(b.len()), |((i, _), _)| i);
    a.get(..n).unwrap_or("")
}

fn common_suffix<'a>(a: &'a str, b: &str) -> &'a str {
    let n: usize = a
        .chars()
        .rev()
        .zip(b.chars().rev())
        .take_while(|(x, y)| x == y)
        .map(|(x, _)| x.len_utf8())
        .sum();
    a.get(a.len() - n..).unwrap_or("")
}

fn pair_by(rgb: &[ImageFile], nir: &[ImageFile], ra: &Affixes, na: &Affixes) -> Pairs {
    let mut nir_by_key: HashMap<&str, usize> = HashMap::new();
    let mut clash = false;
    for (i, f) in nir.iter().enumerate() {
        clash |= nir_by_key.insert(na.key(&f.stem), i).is_some();
    }
    let mut rgb_keys = HashMap::new();
    for f in rgb {
        clash |= rgb_keys.insert(ra.key(&f.stem), ()).is_some();
    }
    if clash {
        // Taking the affixes off made two files of one side equal: not a pairing by name.
        return Pairs {
            rgb_only: rgb.iter().map(|f| f.path.clone()).collect(),
            nir_only: nir.iter().map(|f| f.path.clone()).collect(),
            ..Pairs::default()
        };
    }
    let mut used = vec![false; nir.len()];
    let mut out = Pairs::default();
    for f in rgb {
        let partner = nir_by_key.get(ra.key(&f.stem)).copied();
        match partner.and_then(|i| nir.get(i).map(|n| (i, n))) {
            Some((i, n)) => {
                if let Some(u) = used.get_mut(i) {
                    *u = true;
                }
                out.pairs
                    .push((frame_name(&f.stem, ra, na), f.path.clone(), n.path.clone()));
            }
            None => out.rgb_only.push(f.path.clone()),
        }
    }
    out.nir_only = nir
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|(f, _)| f.path.clone())
        .collect();
    out
}

/// The RGB stem without the parts of its affixes that differ from the NIR side's, separators
/// left at the ends trimmed (`cam_rgb_0001` next to `cam_nir_0001` is `cam_0001`).
fn frame_name(stem: &str, ra: &Affixes, na: &Affixes) -> String {
    let shared_prefix = common_prefix(&ra.prefix, &na.prefix);
    let shared_suffix = common_suffix(&ra.suffix, &na.suffix);
    let middle = ra.key(stem);
    let joined = format!("{shared_prefix}{middle}{shared_suffix}");
    let trimmed = joined.trim_matches(|c: char| matches!(c, '_' | '-' | '.' | ' '));
    if trimmed.is_empty() {
        stem.to_owned()
    } else {
        trimmed.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files(stems: &[&str]) -> Vec<ImageFile> {
        stems
            .iter()
            .map(|s| ImageFile {
                stem: (*s).to_owned(),
                path: PathBuf::from(format!("{s}.png")),
            })
            .collect()
    }

    fn names(p: &Pairs) -> Vec<&str> {
        p.pairs.iter().map(|(n, _, _)| n.as_str()).collect()
    }

    #[test]
    fn equal_stems_pair() {
        let p = pair(&files(&["0001", "0002", "0003"]), &files(&["0001", "0003"]));
        assert_eq!(names(&p), ["0001", "0003"]);
        assert_eq!(p.rgb_only, [PathBuf::from("0002.png")]);
        assert!(p.nir_only.is_empty());
    }

    #[test]
    fn suffixes_and_prefixes_come_off() {
        let p = pair(
            &files(&["IMG_0001_rgb", "IMG_0002_rgb"]),
            &files(&["IMG_0001_nir", "IMG_0002_nir", "IMG_0003_nir"]),
        );
        assert_eq!(names(&p), ["IMG_0001", "IMG_0002"]);
        assert_eq!(p.nir_only, [PathBuf::from("IMG_0003_nir.png")]);
        let p = pair(
            &files(&["cam_rgb_0009", "cam_rgb_0010"]),
            &files(&["cam_nir_0009", "cam_nir_0010"]),
        );
        assert_eq!(names(&p), ["cam_0009", "cam_0010"]);
        let p = pair(
            &files(&["RGB0001", "RGB0002"]),
            &files(&["NIR0001", "NIR0002"]),
        );
        assert_eq!(names(&p), ["0001", "0002"]);
    }

    #[test]
    fn names_that_do_not_match_stay_apart() {
        let p = pair(&files(&["a1", "b2"]), &files(&["c3", "d4"]));
        assert!(p.pairs.is_empty());
        assert_eq!(p.rgb_only.len(), 2);
        assert_eq!(p.nir_only.len(), 2);
        let p = pair(&files(&["0001", "0002"]), &[]);
        assert_eq!(p.rgb_only.len(), 2);
    }

    #[test]
    fn one_file_each_is_a_pair() {
        let p = pair(&files(&["field_rgb"]), &files(&["field_nir"]));
        assert_eq!(names(&p), ["field"]);
        // The name one frame gets is the name it would get among many.
        let p = pair(&files(&["IMG_0000_rgb"]), &files(&["IMG_0000_nir"]));
        assert_eq!(names(&p), ["IMG_0000"]);
        let p = pair(&files(&["RGB0007"]), &files(&["NIR0007"]));
        assert_eq!(names(&p), ["0007"]);
        let p = pair(&files(&["0001"]), &files(&["0001"]));
        assert_eq!(names(&p), ["0001"]);
        // Names that differ in their digits are two frames' names: the RGB one is kept.
        let p = pair(&files(&["IMG_0001"]), &files(&["IMG_0002"]));
        assert_eq!(names(&p), ["IMG_0001"]);
        let p = pair(&files(&["a"]), &files(&["b"]));
        assert_eq!(names(&p), ["a"]);
    }
}
