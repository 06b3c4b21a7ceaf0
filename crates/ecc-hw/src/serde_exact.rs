//! Fixed-length arrays in configuration files that refuse extra items.
//!
//! serde's own `[T; N]` reads the first `N` items and ignores whatever follows, so
//! `torque_max = [4.0, 2.0, 2.0, "junk"]` would be taken as three limits. [`array`] reads the
//! `N` items and then counts the rest: any at all is an error, which the TOML reader reports with
//! the key and its line ("invalid length 4, expected an array of exactly 3 items").
//! Use it as `#[serde(deserialize_with = "crate::serde_exact::array")]`.

use core::fmt;
use core::marker::PhantomData;

use serde::de::{self, Deserializer, IgnoredAny, SeqAccess, Visitor};
use serde::Deserialize;

/// An array of exactly `N` items (module docs).
///
/// # Errors
/// Fewer or more than `N` items, or an item of the wrong type.
pub(crate) fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de> + Copy + Default,
{
    struct Exact<T, const N: usize>(PhantomData<T>);

    impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de> for Exact<T, N> {
        type Value = [T; N];

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(f, "an array of exactly {N} items")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
            let mut out = [T::default(); N];
            for (i, slot) in out.iter_mut().enumerate() {
                *slot = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(i, &self))?;
            }
            // Whatever the extra items are (numbers, strings, tables), they are counted.
            let mut len = N;
            while seq.next_element::<IgnoredAny>()?.is_some() {
                len += 1;
            }
            if len > N {
                return Err(de::Error::invalid_length(len, &self));
            }
            Ok(out)
        }
    }

    d.deserialize_seq(Exact::<T, N>(PhantomData))
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    struct Plain {
        a: [f64; 3],
    }

    #[derive(Debug, Deserialize)]
    struct Exact {
        #[serde(deserialize_with = "super::array")]
        a: [f64; 3],
    }

    #[test]
    fn extra_items_of_any_kind_are_refused_with_the_key_and_line() {
        // The defect this module exists for: serde's arrays drop the extra items silently.
        let junk = "x = 1\na = [4.0, 2.0, 2.0, \"junk\"]\n";
        assert_eq!(
            toml::from_str::<Plain>(junk).map(|p| p.a).ok(),
            Some([4.0, 2.0, 2.0])
        );
        for text in [
            junk,
            "x = 1\na = [4.0, 2.0, 2.0, 5.0]\n",
            "x = 1\na = [4.0, 2.0, 2.0, {b = 1}, []]\n",
            "x = 1\na = [4.0, 2.0]\n",
            "x = 1\na = [4.0, 2.0, \"x\"]\n",
        ] {
            #[derive(Debug, Deserialize)]
            #[allow(dead_code)]
            struct Doc {
                x: i32,
                #[serde(deserialize_with = "super::array")]
                a: [f64; 3],
            }
            let e = toml::from_str::<Doc>(text).unwrap_err().to_string();
            assert!(e.contains("line 2") && e.contains("invalid"), "{text}: {e}");
        }
        assert_eq!(
            toml::from_str::<Exact>("a = [1.0, 2.0, 3.0]").unwrap().a,
            [1.0, 2.0, 3.0]
        );
        let e = toml::from_str::<Exact>(junk.trim_start_matches("x = 1\n")).unwrap_err();
        assert!(
            e.to_string()
                .contains("invalid length 4, expected an array of exactly 3 items"),
            "{e}"
        );
    }
}
