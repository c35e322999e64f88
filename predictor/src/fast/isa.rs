//! The instruction sets the kernels are compiled for, chosen at run time.
//!
//! Each kernel body is written once (generic over lane count, `#[inline(always)]`); [`kernel!`]
//! compiles it into one function per instruction set and dispatches on an [`Isa`] argument, so
//! one source gives a portable build, an AVX2 + FMA build and an AVX-512 build, and tests can
//! run each one the machine has.

/// An instruction set the fast engine's kernels can run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Isa {
    /// The target's baseline (x86-64: SSE2).
    Portable,
    /// AVX2 with FMA (x86-64).
    Avx2Fma,
    /// AVX-512 (F and VL) with AVX2 and FMA (x86-64): 16-lane products and transforms.
    Avx512,
}

/// Every instruction set, narrowest first.
const ALL: [Isa; 3] = [Isa::Portable, Isa::Avx2Fma, Isa::Avx512];

impl Isa {
    /// The widest instruction set this machine supports.
    pub fn detect() -> Self {
        ALL.into_iter()
            .rev()
            .find(|isa| isa.supported())
            .unwrap_or(Self::Portable)
    }

    /// Every instruction set this machine can run, portable first.
    pub fn available() -> Vec<Self> {
        ALL.into_iter().filter(|isa| isa.supported()).collect()
    }

    /// Whether this machine can run kernels compiled for it.
    pub fn supported(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            match self {
                Self::Portable => true,
                Self::Avx2Fma => has!("avx2") && has!("fma"),
                Self::Avx512 => has!("avx2") && has!("fma") && has!("avx512f") && has!("avx512vl"),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == Self::Portable
        }
    }

    /// Short name (`portable`, `avx2+fma`, `avx512`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Portable => "portable",
            Self::Avx2Fma => "avx2+fma",
            Self::Avx512 => "avx512",
        }
    }
}

impl std::str::FromStr for Isa {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ALL.into_iter()
            .find(|i| i.name() == s)
            .ok_or_else(|| format!("unknown instruction set {s:?} (portable, avx2+fma, avx512)"))
    }
}

/// `fn name(isa: Isa, args…)`: the body compiled once per instruction set, run on `isa`'s.
///
/// The body is `#[inline(always)]`, and so must be every kernel it calls, so that all of it is
/// generated with the target's features. It sees `FMA`: whether `mul_add` is one instruction
/// there (without it `mul_add` is a slow software call, so the portable build multiplies and
/// adds instead), and `WIDE`: whether 16-lane vectors are one register (AVX-512).
macro_rules! kernel {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        $vis fn $name(isa: $crate::fast::Isa, $($arg: $ty),*) {
            #[inline(always)]
            fn body<const FMA: bool, const WIDE: bool>($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            fn avx2_fma($($arg: $ty),*) {
                body::<true, false>($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
            fn avx512($($arg: $ty),*) {
                body::<true, true>($($arg),*)
            }
            match isa {
                #[cfg(target_arch = "x86_64")]
                #[allow(unsafe_code)]
                // SAFETY: an `Isa` other than `Portable` reaches the kernels only after
                // `supported()` (`FastSnapshot::with_isa`) or `detect()` found its features.
                $crate::fast::Isa::Avx2Fma => unsafe { avx2_fma($($arg),*) },
                #[cfg(target_arch = "x86_64")]
                #[allow(unsafe_code)]
                // SAFETY: as above.
                $crate::fast::Isa::Avx512 => unsafe { avx512($($arg),*) },
                _ => body::<{ cfg!(target_feature = "fma") }, false>($($arg),*),
            }
        }
    };
}
pub(super) use kernel;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_the_portable_path_is_always_there() {
        for isa in ALL {
            assert_eq!(isa.name().parse::<Isa>(), Ok(isa));
        }
        let err = "sse4".parse::<Isa>().expect_err("unknown");
        assert!(err.contains("portable, avx2+fma, avx512"), "{err}");
        assert_eq!(Isa::available()[0], Isa::Portable);
        assert!(Isa::detect().supported());
    }

    /// The widest instruction set available is the one detected, and one named in
    /// `CROSSLOOP_EXPECT_ISA` (set by `bench/avx512_emulated.sh`) is available: a run meant for
    /// the AVX-512 kernels fails instead of testing only the narrower ones.
    #[test]
    fn the_expected_instruction_set_is_detected() {
        let available = Isa::available();
        assert_eq!(available.last(), Some(&Isa::detect()));
        if let Ok(name) = std::env::var("CROSSLOOP_EXPECT_ISA") {
            let isa: Isa = name
                .parse()
                .expect("CROSSLOOP_EXPECT_ISA names an instruction set");
            assert!(
                available.contains(&isa),
                "{name} expected, available: {available:?}"
            );
        }
    }
}
