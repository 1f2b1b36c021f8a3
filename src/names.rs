//! Names of the library's choice enums (perception mode, method, finger set, ...), defined
//! once and shared by scenario files, the command line and the Python package.

/// An enum whose every value has a stable lower-case name.
pub trait Named: Sized + Copy + 'static {
    /// What the enum chooses, for messages (`perception`, `method`).
    const KIND: &'static str;
    /// Every value, in order.
    const ALL: &'static [Self];
    /// The value's name.
    fn name(self) -> &'static str;

    /// Every name, in order.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|v| v.name()).collect()
    }

    /// The value called `name`, or an error listing the allowed names.
    fn from_name(name: &str) -> Result<Self, UnknownName> {
        Self::ALL.iter().copied().find(|v| v.name() == name).ok_or_else(|| UnknownName {
            kind: Self::KIND,
            given: name.to_string(),
            allowed: Self::names().join(", "),
        })
    }
}

/// A name that is not one of an enum's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown {kind} '{given}' (allowed: {allowed})")]
pub struct UnknownName {
    /// What was being chosen.
    pub kind: &'static str,
    /// The name given.
    pub given: String,
    /// The allowed names.
    pub allowed: String,
}

/// Implements [`Named`], `FromStr` and `Display` for an enum from its value–name pairs.
macro_rules! named_enum {
    ($ty:ty, $kind:literal, { $($value:expr => $name:literal),+ $(,)? }) => {
        impl $crate::names::Named for $ty {
            const KIND: &'static str = $kind;
            const ALL: &'static [Self] = &[$($value),+];
            fn name(self) -> &'static str {
                $(if self == $value {
                    return $name;
                })+
                unreachable!("every value is listed")
            }
        }

        impl std::str::FromStr for $ty {
            type Err = $crate::names::UnknownName;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                <$ty as $crate::names::Named>::from_name(s)
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str($crate::names::Named::name(*self))
            }
        }
    };
}
pub(crate) use named_enum;
