//! Sequence ids (`A-W4` and its folder spelling `A_W4`), weeks after germination, natural order.

use std::cmp::Ordering;

/// The canonical spelling of a sequence id: `A_W4` (a plantcentroids folder name) becomes `A-W4`.
pub fn canonical_sequence_id(name: &str) -> String {
    name.replace('_', "-")
}

/// Whether two sequence ids name the same sequence, `_` and `-` being the same separator.
pub fn sequence_ids_match(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.chars()
            .zip(b.chars())
            .all(|(x, y)| x == y || (matches!(x, '-' | '_') && matches!(y, '-' | '_')))
}

/// Why `name` cannot name a file or folder that stemmark writes (a sequence's output folder, a
/// frame's file), if it cannot: it must be one plain path component, so that no output built
/// from it leaves the folder it is written into (`../x`, `/abs`, `a/b`, `.`, `C:\x`).
pub fn plain_name_problem(name: &str) -> Option<&'static str> {
    if name.is_empty() {
        Some("is empty")
    } else if name == "." || name == ".." {
        Some("is a relative folder, not a name")
    } else if name.contains(['/', '\\']) {
        Some("contains a path separator")
    } else if name.contains('\0') {
        Some("contains a NUL character")
    } else if name.starts_with('.') {
        Some("starts with a dot (hidden, and a folder stemmark keeps for itself)")
    } else {
        None
    }
}

/// Weeks after germination parsed from a sequence id: the last `-`/`_`-separated part of the form
/// `W<digits>` (or `w<digits>`): `A-W4` → 4, `B_W12` → 12, `field-3` → none.
pub fn parse_weeks(id: &str) -> Option<u32> {
    id.rsplit(['-', '_']).find_map(|part| {
        let digits = part.strip_prefix(['W', 'w'])?;
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        digits.parse().ok()
    })
}

/// Natural order of file names: runs of ASCII digits compare by their numeric value, so `f2`
/// comes before `f10`. Equal-valued runs with different zero padding, and otherwise equal names,
/// fall back to plain byte order, so the order is total and deterministic.
///
/// Written by hand: it is a dozen lines and the frame names are the only thing sorted this way.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut x, mut y) = (a.as_bytes(), b.as_bytes());
    loop {
        match (x.first(), y.first()) {
            (None, None) => return a.cmp(b),
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(cx), Some(cy)) if cx.is_ascii_digit() && cy.is_ascii_digit() => {
                let (nx, rx) = split_digits(x);
                let (ny, ry) = split_digits(y);
                let (tx, ty) = (trim_zeros(nx), trim_zeros(ny));
                let by_value = tx.len().cmp(&ty.len()).then_with(|| tx.cmp(ty));
                if by_value != Ordering::Equal {
                    return by_value;
                }
                (x, y) = (rx, ry);
            }
            (Some(cx), Some(cy)) => {
                if cx != cy {
                    return cx.cmp(cy);
                }
                (x, y) = (&x[1..], &y[1..]);
            }
        }
    }
}

fn split_digits(s: &[u8]) -> (&[u8], &[u8]) {
    let n = s.iter().take_while(|b| b.is_ascii_digit()).count();
    s.split_at(n)
}

fn trim_zeros(s: &[u8]) -> &[u8] {
    let n = s.iter().take_while(|&&b| b == b'0').count();
    &s[n..]
}

/// The last run of ASCII digits in a name, as written: `rgb_00017` → `00017`.
pub(crate) fn last_number(name: &str) -> Option<&str> {
    let end = name.rfind(|c: char| c.is_ascii_digit())? + 1;
    let head = name.get(..end)?;
    let start = head
        .char_indices()
        .rev()
        .find(|(_, c)| !c.is_ascii_digit())
        .map_or(0, |(i, c)| i + c.len_utf8());
    head.get(start..)
}

#[cfg(test)]
mod plain_name_tests {
    use super::plain_name_problem;

    #[test]
    fn only_one_plain_component_names_an_output() {
        for ok in ["A-W4", "field 3", "B_W12.v2"] {
            assert_eq!(plain_name_problem(ok), None, "{ok}");
        }
        for bad in [
            "", ".", "..", "../../x", "/tmp/x", "a/b", "a\\b", ".hidden", "a\0b",
        ] {
            assert!(plain_name_problem(bad).is_some(), "{bad:?}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids() {
        assert_eq!(canonical_sequence_id("A_W4"), "A-W4");
        assert!(sequence_ids_match("A_W4", "A-W4"));
        assert!(sequence_ids_match("A-W4", "A-W4"));
        assert!(!sequence_ids_match("A-W4", "A-W5"));
        assert!(!sequence_ids_match("A-W4", "A-W40"));
        assert_eq!(parse_weeks("A-W4"), Some(4));
        assert_eq!(parse_weeks("B_W12"), Some(12));
        assert_eq!(parse_weeks("field-3"), None);
        assert_eq!(parse_weeks("W"), None);
        assert_eq!(parse_weeks("A-W99999999999"), None);
    }

    #[test]
    fn natural_order() {
        let mut names = vec!["f10", "f2", "f1", "f02", "e", "f", "g1"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["e", "f", "f1", "f02", "f2", "f10", "g1"]);
        assert_eq!(natural_cmp("a", "a"), Ordering::Equal);
    }

    #[test]
    fn numbers() {
        assert_eq!(last_number("rgb_00017"), Some("00017"));
        assert_eq!(last_number("12ab"), Some("12"));
        assert_eq!(last_number("abc"), None);
        assert_eq!(last_number("a1b22"), Some("22"));
        assert_eq!(last_number("é12"), Some("12"));
        assert_eq!(last_number("12é"), Some("12"));
    }

    proptest::proptest! {
        #[test]
        fn natural_order_is_a_total_order(a in "[a-c0-2]{0,6}", b in "[a-c0-2]{0,6}", c in "[a-c0-2]{0,6}") {
            proptest::prop_assert_eq!(natural_cmp(&a, &b), natural_cmp(&b, &a).reverse());
            proptest::prop_assert_eq!(natural_cmp(&a, &b) == Ordering::Equal, a == b);
            if natural_cmp(&a, &b) != Ordering::Greater && natural_cmp(&b, &c) != Ordering::Greater {
                proptest::prop_assert_ne!(natural_cmp(&a, &c), Ordering::Greater);
            }
        }

        #[test]
        fn numbers_compare_by_value(n in 0u64..100_000, m in 0u64..100_000, pad in 0usize..4) {
            let a = format!("frame{n:0pad$}.png");
            let b = format!("frame{m}.png");
            if n != m {
                proptest::prop_assert_eq!(natural_cmp(&a, &b), n.cmp(&m));
            }
        }
    }
}
