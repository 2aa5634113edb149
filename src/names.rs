//! Closed sets of names (methods, splits, surrogates, ...) as enums with exactly
//! one string form each.
//!
//! Why: the same names appear in configs, in artifacts' string columns, in
//! reports and in code. Spelling each once, in [`named_enum!`](crate::named_enum), means a typo is a
//! compile error in code and a clear message in a config or a table
//! ("unknown split `tset` (expected one of: train, validation, test)"), and the
//! string a table stores is the string a config accepts.

/// An enum with one string form per variant.
pub trait Named: Sized + Copy + Eq + 'static {
    /// What the names are of, for messages (`"split"`).
    const WHAT: &'static str;
    /// Every variant, in declaration order.
    const ALL: &'static [Self];
    fn as_str(self) -> &'static str;

    fn parse(s: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.as_str() == s)
    }

    /// [`Named::parse`] with a message listing the accepted names.
    fn parse_or_explain(s: &str) -> Result<Self, String> {
        Self::parse(s).ok_or_else(|| {
            let all: Vec<&str> = Self::ALL.iter().map(|v| v.as_str()).collect();
            format!(
                "unknown {} `{s}` (expected one of: {})",
                Self::WHAT,
                all.join(", ")
            )
        })
    }
}

/// Declares a [`Named`] enum with `Display`, `Serialize` and `Deserialize` by
/// its string forms:
///
/// ```ignore
/// named_enum! {
///     /// Which part of the data an environment belongs to.
///     pub enum Split: "split" { Train = "train", Validation = "validation", Test = "test" }
/// }
/// ```
#[macro_export]
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident : $what:literal {
            $( $(#[$vmeta:meta])* $variant:ident = $s:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        $vis enum $name {
            $( $(#[$vmeta])* $variant ),+
        }

        impl $crate::names::Named for $name {
            const WHAT: &'static str = $what;
            const ALL: &'static [Self] = &[$($name::$variant),+];
            fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $s),+
                }
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str($crate::names::Named::as_str(*self))
            }
        }

        impl ::serde::Serialize for $name {
            fn serialize<S: ::serde::Serializer>(&self, s: S) -> ::std::result::Result<S::Ok, S::Error> {
                s.serialize_str($crate::names::Named::as_str(*self))
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $name {
            fn deserialize<D: ::serde::Deserializer<'de>>(d: D) -> ::std::result::Result<Self, D::Error> {
                let s = <String as ::serde::Deserialize>::deserialize(d)?;
                <$name as $crate::names::Named>::parse_or_explain(&s)
                    .map_err(<D::Error as ::serde::de::Error>::custom)
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::Named;

    crate::named_enum! {
        /// A test set of names.
        enum Colour: "colour" { Red = "red", DarkBlue = "dark_blue" }
    }

    #[test]
    fn one_string_form_each_way() {
        for &c in Colour::ALL {
            assert_eq!(Colour::parse(c.as_str()), Some(c));
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(serde_json::from_str::<Colour>(&json).unwrap(), c);
        }
        assert_eq!(Colour::DarkBlue.to_string(), "dark_blue");
        let e = serde_json::from_str::<Colour>("\"green\"").unwrap_err();
        assert!(
            e.to_string()
                .contains("unknown colour `green` (expected one of: red, dark_blue)"),
            "{e}"
        );
    }
}
