//! Units a spec may be written in, and their conversion to one consistent system.
//!
//! The numerical core works in a *consistent* system chosen by the spec's stiffness
//! unit: torque·angle⁻¹ and mass moment of inertia such that `K / J` is in s⁻².
//!
//! | stiffness      | consistent mass inertia | length | torque |
//! |----------------|-------------------------|--------|--------|
//! | `in*lb/rad`    | lb·in·s²                | in     | in·lb  |
//! | `ft*lb/rad`    | lb·in·s² (k × 12)       | in     | in·lb  |
//! | `N*m/rad`      | kg·m²                   | m      | N·m    |
//!
//! Inertias in *weight* units (`lb*in^2`, as in the memorandum) are divided by `g`
//! (in/s², 386 by default); mass units (`lb*in*s^2`, `slug*ft^2`, `kg*m^2`) are
//! converted by exact factors.

use std::fmt;

/// Inch-pounds per newton-metre (exact from 1 lbf = 4.4482216152605 N, 1 in = 0.0254 m).
pub const IN_LB_PER_N_M: f64 = 1.0 / (4.448_221_615_260_5 * 0.0254);

/// The memorandum's gravitational acceleration, in/s².
pub const G_IN_S2: f64 = 386.0;

/// Standard gravity, m/s².
pub const G_M_S2: f64 = 9.80665;

/// The unit system the numerical core works in, fixed by the stiffness unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum System {
    /// in, in·lb, lb·in·s² (the memorandum's).
    InchPound,
    /// m, N·m, kg·m².
    Si,
}

impl System {
    pub const ALL: [System; 2] = [System::InchPound, System::Si];

    /// A torque's unit in column and topic names: `in_lb`, `n_m`.
    pub fn torque_suffix(self) -> &'static str {
        TorqueUnit::of(self).suffix()
    }

    /// The name of a torque quantity in this system: `stem` and the torque suffix
    /// (`torque_peak_in_lb`, `torque_peak_n_m`).
    pub fn torque_name(self, stem: &str) -> String {
        format!("{stem}_{}", self.torque_suffix())
    }

    /// The stem and system of a name made by [`System::torque_name`]
    /// (`torque_peak_n_m` → `torque_peak`, SI).
    pub fn split_torque_name(name: &str) -> Option<(&str, System)> {
        System::ALL.into_iter().find_map(|system| {
            let stem = name
                .strip_suffix(system.torque_suffix())?
                .strip_suffix('_')?;
            Some((stem, system))
        })
    }

    /// A torque's unit as the console, reports and figures print it: `in·lb`, `N·m`.
    pub fn torque_display(self) -> &'static str {
        match self {
            System::InchPound => "in·lb",
            System::Si => "N·m",
        }
    }

    /// What one torque unit of this system is in `other`'s (1 in·lb = 0.1129848 N·m).
    pub fn torque_factor_to(self, other: System) -> f64 {
        TorqueUnit::of(self).to_system(other)
    }

    /// Label of a torque in this system (file metadata: `in*lb`, `N*m`).
    pub fn torque_label(self) -> &'static str {
        match self {
            System::InchPound => "in*lb",
            System::Si => "N*m",
        }
    }

    /// Label of a length in this system.
    pub fn length_label(self) -> &'static str {
        match self {
            System::InchPound => "in",
            System::Si => "m",
        }
    }

    /// Label of a mass moment of inertia in this system (the generalized-mass unit).
    pub fn mass_inertia_label(self) -> &'static str {
        match self {
            System::InchPound => "lb*in*s^2",
            System::Si => "kg*m^2",
        }
    }

    /// Label of a torsional stiffness in this system.
    pub fn stiffness_label(self) -> &'static str {
        match self {
            System::InchPound => "in*lb/rad",
            System::Si => "N*m/rad",
        }
    }

    /// Default gravitational acceleration in this system's length unit per s².
    pub fn default_g(self) -> f64 {
        match self {
            System::InchPound => G_IN_S2,
            System::Si => G_M_S2,
        }
    }
}

impl fmt::Display for System {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            System::InchPound => f.write_str("inch-pound"),
            System::Si => f.write_str("SI"),
        }
    }
}

/// A stiffness unit a spec may name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StiffnessUnit {
    InLbPerRad,
    FtLbPerRad,
    NmPerRad,
}

impl StiffnessUnit {
    pub const NAMES: &'static [&'static str] = &["in*lb/rad", "ft*lb/rad", "N*m/rad"];

    pub fn parse(text: &str) -> Option<Self> {
        match normalize(text).as_str() {
            "in*lb/rad" | "lb*in/rad" => Some(Self::InLbPerRad),
            "ft*lb/rad" | "lb*ft/rad" => Some(Self::FtLbPerRad),
            "n*m/rad" => Some(Self::NmPerRad),
            _ => None,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Self::InLbPerRad => "in*lb/rad",
            Self::FtLbPerRad => "ft*lb/rad",
            Self::NmPerRad => "N*m/rad",
        }
    }

    pub fn system(self) -> System {
        match self {
            Self::InLbPerRad | Self::FtLbPerRad => System::InchPound,
            Self::NmPerRad => System::Si,
        }
    }

    /// Factor from this unit to the consistent stiffness unit of its system.
    pub fn to_consistent(self) -> f64 {
        match self {
            Self::InLbPerRad | Self::NmPerRad => 1.0,
            Self::FtLbPerRad => 12.0,
        }
    }
}

/// An inertia unit a spec may name: weight units (divided by g) or mass units.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InertiaUnit {
    /// lb·in², weight units: mass inertia = value / g.
    LbIn2Weight,
    /// lb·in·s², mass units.
    LbInS2,
    /// slug·ft² = 12 lb·in·s².
    SlugFt2,
    /// kg·m².
    KgM2,
}

impl InertiaUnit {
    pub const NAMES: &'static [&'static str] = &["lb*in^2", "lb*in*s^2", "slug*ft^2", "kg*m^2"];

    pub fn parse(text: &str) -> Option<Self> {
        match normalize(text).as_str() {
            "lb*in^2" | "lb*in2" | "in^2*lb" => Some(Self::LbIn2Weight),
            "lb*in*s^2" | "lb*s^2*in" => Some(Self::LbInS2),
            "slug*ft^2" => Some(Self::SlugFt2),
            "kg*m^2" => Some(Self::KgM2),
            _ => None,
        }
    }

    /// The unit as written in specs (`lb*in^2`).
    pub fn label(self) -> &'static str {
        match self {
            Self::LbIn2Weight => "lb*in^2",
            Self::LbInS2 => "lb*in*s^2",
            Self::SlugFt2 => "slug*ft^2",
            Self::KgM2 => "kg*m^2",
        }
    }

    /// Whether the unit is a weight unit, which needs `g`.
    pub fn is_weight(self) -> bool {
        matches!(self, Self::LbIn2Weight)
    }

    /// Factor from this unit to the mass inertia of `system`; `g` is in in/s² and is
    /// used only by weight units.
    pub fn to_mass_inertia(self, system: System, g_in_s2: f64) -> f64 {
        let in_inch_pound = match self {
            Self::LbIn2Weight => 1.0 / g_in_s2,
            Self::LbInS2 => 1.0,
            Self::SlugFt2 => 12.0,
            Self::KgM2 => IN_LB_PER_N_M,
        };
        match system {
            System::InchPound => in_inch_pound,
            System::Si => in_inch_pound / IN_LB_PER_N_M,
        }
    }
}

/// A torque unit a strain-gauge channel may be in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TorqueUnit {
    InLb,
    FtLb,
    NM,
}

impl TorqueUnit {
    pub const NAMES: &'static [&'static str] = &["in*lb", "ft*lb", "N*m"];

    pub fn parse(text: &str) -> Option<Self> {
        match normalize(text).as_str() {
            "in*lb" | "lb*in" | "inlb" | "lbin" | "in*lbf" | "lbf*in" | "in*lbs" | "lbs*in"
            | "inch*pound" | "inch*pounds" | "pound*inch" => Some(Self::InLb),
            "ft*lb" | "lb*ft" | "ftlb" | "lbft" | "ft*lbf" | "lbf*ft" | "ft*lbs" | "lbs*ft"
            | "foot*pound" | "foot*pounds" | "pound*foot" => Some(Self::FtLb),
            "n*m" | "m*n" | "nm" | "newton*metre" | "newton*meter" | "newton*metres"
            | "newton*meters" => Some(Self::NM),
            _ => None,
        }
    }

    /// The torque unit of a system.
    pub fn of(system: System) -> Self {
        match system {
            System::InchPound => Self::InLb,
            System::Si => Self::NM,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Self::InLb => "in*lb",
            Self::FtLb => "ft*lb",
            Self::NM => "N*m",
        }
    }

    /// The unit in column and topic names: `in_lb`, `ft_lb`, `n_m`.
    pub fn suffix(self) -> &'static str {
        match self {
            Self::InLb => "in_lb",
            Self::FtLb => "ft_lb",
            Self::NM => "n_m",
        }
    }

    /// The torque unit a column's name states by its suffix (`torque_41_n_m`: N·m;
    /// any case), if any.
    pub fn of_name(name: &str) -> Option<Self> {
        let lower = name.to_ascii_lowercase();
        [Self::InLb, Self::FtLb, Self::NM].into_iter().find(|unit| {
            lower
                .strip_suffix(unit.suffix())
                .is_some_and(|stem| stem.len() > 1 && stem.ends_with('_'))
        })
    }

    /// Factor from this unit to the torque unit of `system`.
    pub fn to_system(self, system: System) -> f64 {
        let in_lb = match self {
            Self::InLb => 1.0,
            Self::FtLb => 12.0,
            Self::NM => IN_LB_PER_N_M,
        };
        match system {
            System::InchPound => in_lb,
            System::Si => in_lb / IN_LB_PER_N_M,
        }
    }
}

/// A length unit for stations and sensor radii.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LengthUnit {
    Inch,
    Metre,
}

impl LengthUnit {
    pub const NAMES: &'static [&'static str] = &["in", "m"];

    pub fn parse(text: &str) -> Option<Self> {
        match normalize(text).as_str() {
            "in" | "inch" | "inches" => Some(Self::Inch),
            "m" | "metre" | "meter" => Some(Self::Metre),
            _ => None,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Self::Inch => "in",
            Self::Metre => "m",
        }
    }

    /// Factor from this unit to the length unit of `system`.
    pub fn to_system(self, system: System) -> f64 {
        match (self, system) {
            (Self::Inch, System::InchPound) | (Self::Metre, System::Si) => 1.0,
            (Self::Metre, System::InchPound) => 1.0 / 0.0254,
            (Self::Inch, System::Si) => 0.0254,
        }
    }
}

/// Lower-cases and strips white space and the `·` and `-` spellings of a product.
fn normalize(text: &str) -> String {
    text.chars()
        .filter(|c| !c.is_whitespace())
        .map(|c| match c {
            '·' | '-' | '.' => '*',
            '²' => '2',
            c => c.to_ascii_lowercase(),
        })
        .collect::<String>()
        .replace("*2", "^2")
        .replace("in2", "in^2")
        .replace("s2", "s^2")
        .replace("ft2", "ft^2")
        .replace("m2", "m^2")
        .replace("^^", "^")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_columns_torque_unit_is_its_names_suffix() {
        for (name, unit) in [
            ("torque_41_in_lb", Some(TorqueUnit::InLb)),
            ("Torque_N_M", Some(TorqueUnit::NM)),
            ("t_ft_lb", Some(TorqueUnit::FtLb)),
            ("torque_41_std_n_m", Some(TorqueUnit::NM)),
            ("in_lb", None),
            ("_n_m", None),
            ("torque_nm", None),
            ("theta43_ddot_rad_s2", None),
            ("torque", None),
        ] {
            assert_eq!(TorqueUnit::of_name(name), unit, "{name}");
        }
        for system in System::ALL {
            let name = system.torque_name("torque_41");
            assert_eq!(TorqueUnit::of_name(&name), Some(TorqueUnit::of(system)));
        }
    }

    #[test]
    fn unit_spellings() {
        assert_eq!(
            StiffnessUnit::parse("in*lb/rad"),
            Some(StiffnessUnit::InLbPerRad)
        );
        assert_eq!(
            StiffnessUnit::parse("in-lb/rad"),
            Some(StiffnessUnit::InLbPerRad)
        );
        assert_eq!(
            StiffnessUnit::parse("N*m/rad"),
            Some(StiffnessUnit::NmPerRad)
        );
        assert_eq!(
            InertiaUnit::parse("lb*in^2"),
            Some(InertiaUnit::LbIn2Weight)
        );
        assert_eq!(InertiaUnit::parse("lb·in²"), Some(InertiaUnit::LbIn2Weight));
        assert_eq!(InertiaUnit::parse("kg*m^2"), Some(InertiaUnit::KgM2));
        assert_eq!(InertiaUnit::parse("furlong"), None);
        assert_eq!(LengthUnit::parse("m"), Some(LengthUnit::Metre));
    }

    #[test]
    fn torque_units() {
        for text in ["in*lb", "in·lb", "lb-in", "in lb", "inlb"] {
            assert_eq!(TorqueUnit::parse(text), Some(TorqueUnit::InLb), "{text}");
        }
        assert_eq!(TorqueUnit::parse("N*m"), Some(TorqueUnit::NM));
        assert_eq!(TorqueUnit::parse("ft-lb"), Some(TorqueUnit::FtLb));
        assert_eq!(TorqueUnit::parse("g"), None);
        assert_eq!(TorqueUnit::FtLb.to_system(System::InchPound), 12.0);
        // 1 N·m = 8.8507 in·lb.
        assert!((TorqueUnit::NM.to_system(System::InchPound) - 8.850_745_8).abs() < 1e-6);
        assert!((TorqueUnit::InLb.to_system(System::Si) * IN_LB_PER_N_M - 1.0).abs() < 1e-15);
        assert_eq!(TorqueUnit::of(System::Si).label(), "N*m");
    }

    #[test]
    fn torque_names_split_back() {
        for system in System::ALL {
            let name = system.torque_name("torque_peak");
            assert_eq!(
                System::split_torque_name(&name),
                Some(("torque_peak", system))
            );
        }
        assert_eq!(System::split_torque_name("torque_peak_rad_s2"), None);
        assert_eq!(System::split_torque_name("in_lb"), None);
    }

    #[test]
    fn slug_ft2_in_weight_units_is_4637() {
        // DESIGN.md: 1 slug·ft² = 144 × 32.2 ≈ 4,637 lb·in² in weight units; with g = 386
        // that is 12.01 lb·in·s², against the exact 12.
        let mass = InertiaUnit::SlugFt2.to_mass_inertia(System::InchPound, G_IN_S2);
        assert_eq!(mass, 12.0);
        assert!((144.0 * 32.2 / G_IN_S2 - mass).abs() / mass < 2e-3);
    }

    #[test]
    fn kg_m2_round_trip() {
        let to_ip = InertiaUnit::KgM2.to_mass_inertia(System::InchPound, G_IN_S2);
        // 1 kg·m² = 8.8507 lb·in·s².
        assert!((to_ip - 8.850_745_8).abs() < 1e-6);
        assert_eq!(InertiaUnit::KgM2.to_mass_inertia(System::Si, G_IN_S2), 1.0);
    }
}
