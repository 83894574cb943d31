//! `gaitlab protocol new`: a marker protocol written from a static trial's marker names (and,
//! with a walk, which of them the walk keeps and which move together). Anatomical landmarks
//! are recognised in the naming conventions of the major systems (`RASI`, `R_ASIS`,
//! `R.ASIS`, `RIGHT_ASIS`, `RASIS`, `asis_r`, `R_IAS`, `R.Knee.Lat` …; a subject prefix
//! `Name:` is dropped); the other markers of a side go to the segment their name points to
//! (thigh, shank, foot: `RTH1`, `R.Shank.Front`, `RTIAP` …) or, with a walk, to the segment
//! they move rigidly with. Recipes follow from what is there:
//!
//! - hips: Harrington (ASIS and PSIS or sacrum); Davis for a Plug-in Gait set (lateral knee
//!   and ankle markers with thigh and tibia wands, no medial markers), as Plug-in Gait does;
//!   Hara for a CGM2 set (the same with thigh and tibia clusters), whose chord centres are
//!   calibrated on the static and carried by the clusters;
//! - knees and ankles: the epicondyle / malleolus midpoint when both are in the static: both
//!   carried by the segment's technical cluster when it has three markers besides the
//!   landmarks (CAST), else the lateral marker as worn and the medial one carried by the
//!   segment's other markers; otherwise Plug-in Gait's chord function from the lateral
//!   marker and the wand;
//! - feet: heel to toe (a toe marker, or the first and fifth metatarsal heads' midpoint);
//! - the trunk, head and arms locked to the pelvis.
//!
//! What could not be placed is said; a protocol lacking a lower-limb joint is not written.

use crate::error::{Error, Result};
use crate::trial::{MarkerData, Side};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// An anatomical landmark a marker name can stand for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    Asis,
    Psis,
    Sacrum,
    LateralKnee,
    MedialKnee,
    LateralAnkle,
    MedialAnkle,
    Heel,
    Toe,
    FirstMetatarsal,
    FifthMetatarsal,
    ThighWand,
    TibiaWand,
    /// The anterior and posterior markers of a wand mounted in the thigh's (shank's) lateral
    /// plane (Codamotion's gait wands).
    ThighWandFront,
    ThighWandBack,
    TibiaWandFront,
    TibiaWandBack,
}

/// Names (upper case, separators removed, side removed) of each role in the conventions of
/// Vicon, Motion Analysis, Qualisys, Codamotion, OpenSim, IST and ISB.
const ROLE_NAMES: &[(Role, &[&str])] = &[
    (Role::Asis, &["ASI", "ASIS", "IAS", "AS", "ANTSUPILIACSPINE"]),
    (Role::Psis, &["PSI", "PSIS", "IPS", "PS", "POSTSUPILIACSPINE"]),
    (
        Role::Sacrum,
        &["SACR", "SACRUM", "SAC", "VSAC", "VSACRAL", "SACRAL", "MPSIS"],
    ),
    (
        Role::LateralKnee,
        &[
            "KNE",
            "KNEE",
            "KNEELAT",
            "LATKNEE",
            "LKNE",
            "LFE",
            "LFC",
            "FLE",
            "LEPI",
            "LATEPI",
            "KNEELATERAL",
        ],
    ),
    (
        Role::MedialKnee,
        &[
            "KNM",
            "KNEM",
            "MKNE",
            "MKN",
            "MKNEE",
            "KNEEMED",
            "MEDKNEE",
            "MFE",
            "MFC",
            "FME",
            "MEPI",
            "MEDEPI",
            "KNEEMEDIAL",
        ],
    ),
    (
        Role::LateralAnkle,
        &[
            "ANK",
            "ANKLE",
            "ANKLELAT",
            "LATANKLE",
            "LMA",
            "LMAL",
            "LM",
            "FAL",
            "LATMAL",
            "ANKLELATERAL",
        ],
    ),
    (
        Role::MedialAnkle,
        &[
            "MED",
            "MMA",
            "MMAL",
            "MM",
            "TAM",
            "ANKM",
            "MANK",
            "MANKLE",
            "ANKLEMED",
            "MEDANKLE",
            "MEDMAL",
            "ANKLEMEDIAL",
        ],
    ),
    (Role::Heel, &["HEE", "HEEL", "CAL", "FCC", "CALC", "CALCANEUS"]),
    (Role::Toe, &["TOE", "TO", "TOETIP", "TOE2", "MT2", "FM2", "MH2", "TTOE"]),
    (
        Role::FirstMetatarsal,
        &["MT1", "FM1", "FMH", "MH1", "MET1", "TOEMED", "PM1", "MT1H"],
    ),
    (
        Role::FifthMetatarsal,
        &["MT5", "FM5", "MH5", "MET5", "TOELAT", "MT5H", "VMH"],
    ),
    (Role::ThighWand, &["THI", "THIGH", "THIGHWAND"]),
    (Role::TibiaWand, &["TIB", "SHA", "SHANK", "TIBWAND", "SHANKWAND"]),
    (Role::ThighWandFront, &["ANTFEM", "FEMANT", "THIGHANT", "ANTTHIGH"]),
    (Role::ThighWandBack, &["POSTFEM", "FEMPOST", "THIGHPOST", "POSTTHIGH"]),
    (Role::TibiaWandFront, &["ANTTIB", "TIBANT", "SHANKANT", "ANTSHANK"]),
    (Role::TibiaWandBack, &["POSTTIB", "TIBPOST", "SHANKPOST", "POSTSHANK"]),
];

/// A marker name split into its side and its body (upper case, separators removed).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NameParts {
    pub side: Option<Side>,
    pub body: String,
}

/// Split a marker name: a subject prefix (`Name:`) dropped, the side found as a word
/// (`RIGHT_`, `_R`, `.L`, `asis_r`), a prefix letter before a separator or an upper-case
/// letter (`R.ASIS`, `RASI`, `rASIS`), or a suffix letter after a separator.
pub fn split_name(name: &str) -> NameParts {
    let name = name.rsplit(':').next().unwrap_or(name).trim();
    let clean = |s: &str| -> String {
        s.chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .collect::<String>()
            .to_ascii_uppercase()
    };
    let words: Vec<&str> = name
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    let side_word = |w: &str| match w.to_ascii_uppercase().as_str() {
        "R" | "RIGHT" | "RT" => Some(Side::Right),
        "L" | "LEFT" | "LT" => Some(Side::Left),
        _ => None,
    };
    if words.len() >= 2 {
        if let Some(s) = side_word(words[0]) {
            return NameParts {
                side: Some(s),
                body: clean(&words[1..].concat()),
            };
        }
        if let Some(s) = side_word(words[words.len() - 1]) {
            return NameParts {
                side: Some(s),
                body: clean(&words[..words.len() - 1].concat()),
            };
        }
    }
    let joined = words.concat();
    for (p, s) in [("RIGHT", Side::Right), ("LEFT", Side::Left)] {
        if joined.len() > p.len() && joined.to_ascii_uppercase().starts_with(p) {
            return NameParts {
                side: Some(s),
                body: clean(&joined[p.len()..]),
            };
        }
    }
    let mut chars = joined.chars();
    if let (Some(first), Some(second)) = (chars.next(), chars.clone().next()) {
        let side = match first {
            'R' | 'r' => Some(Side::Right),
            'L' | 'l' => Some(Side::Left),
            _ => None,
        };
        // `RASI`, `rASIS`: the side letter before an upper-case letter or a digit.
        if let Some(s) = side
            && (second.is_ascii_uppercase() || second.is_ascii_digit())
            && joined.len() >= 3
        {
            return NameParts {
                side: Some(s),
                body: clean(chars.as_str()),
            };
        }
    }
    NameParts {
        side: None,
        body: clean(&joined),
    }
}

/// The role a name's body stands for, if any.
fn role_of(body: &str) -> Option<Role> {
    ROLE_NAMES
        .iter()
        .find(|(_, names)| names.contains(&body))
        .map(|(r, _)| *r)
}

/// The lower-limb segment a non-landmark marker's body points to.
fn segment_hint(body: &str) -> Option<&'static str> {
    const HINTS: &[(&str, &[&str])] = &[
        // Upper-body words first (`SHOULDER` is no shank marker): on no lower-limb segment.
        (
            "upper",
            &[
                "SHOULDER", "SHO", "ACROM", "CLAV", "STERN", "STRN", "ELB", "MELB", "WRI", "WR", "FIN", "HAND",
                "BICEP", "FOREARM", "UPA", "FRA", "HEAD", "HD", "FHD", "BHD", "TEMPLE", "NECK", "C7", "T10", "BAK",
                "CHEST",
            ],
        ),
        ("thigh", &["THIGH", "FEM", "TH", "THI", "GRT", "GT", "TROC"]),
        (
            "shank",
            &[
                "SHANK", "TIB", "SHA", "SK", "TB", "TI", "SH", "TTB", "TT", "FIB", "CALF", "LEG",
            ],
        ),
        (
            "foot",
            &["FOOT", "MIDFOOT", "FT", "MT", "TOE", "HEEL", "CAL", "DFT", "MET"],
        ),
        ("pelvis", &["PELVIS", "PELV", "PV", "SAC", "ILIAC"]),
    ];
    HINTS
        .iter()
        .find(|(_, prefixes)| prefixes.iter().any(|p| body.starts_with(p)))
        .map(|(s, _)| *s)
}

/// The recognised markers of a static (and walk).
#[derive(Debug, Default)]
struct Found {
    /// (role, side) → marker name.
    roles: BTreeMap<(Role, Option<SideKey>), String>,
    /// (segment, side) → cluster markers.
    clusters: BTreeMap<(&'static str, Option<SideKey>), Vec<String>>,
    unplaced: Vec<String>,
}

/// Side as an ordered key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum SideKey {
    Right,
    Left,
}

impl SideKey {
    fn of(s: Side) -> SideKey {
        if s == Side::Right {
            SideKey::Right
        } else {
            SideKey::Left
        }
    }
    fn letter(self) -> &'static str {
        if self == SideKey::Right { "R" } else { "L" }
    }
    fn seg(self, s: &str) -> String {
        format!("{}_{s}", if self == SideKey::Right { "r" } else { "l" })
    }
}

/// Median over frames of the distance between two tracks, and its spread (p90 − p10).
fn distance_spread(a: &[crate::math::Vec3], b: &[crate::math::Vec3]) -> Option<(f64, f64)> {
    let mut d: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .filter(|x| x.is_finite())
        .collect();
    if d.len() < 20 {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some((d[d.len() / 2], d[d.len() * 9 / 10] - d[d.len() / 10]))
}

fn recognise(stat: &MarkerData, walk: Option<&MarkerData>) -> Found {
    let mut f = Found::default();
    let mut rest = Vec::new();
    for m in &stat.markers {
        let parts = split_name(&m.name);
        let side = parts.side.map(SideKey::of);
        match role_of(&parts.body) {
            // Sides of a sacrum are its PSIS (`R.Sac`?): keep the first of each key.
            Some(Role::Sacrum) if side.is_none() => {
                f.roles.entry((Role::Sacrum, None)).or_insert_with(|| m.name.clone());
            }
            Some(r) if side.is_some() => {
                f.roles.entry((r, side)).or_insert_with(|| m.name.clone());
            }
            _ => rest.push((m.name.clone(), parts)),
        }
    }
    for (name, parts) in rest {
        let side = parts.side.map(SideKey::of);
        match (segment_hint(&parts.body), side) {
            (Some("upper"), _) => f.unplaced.push(name),
            (Some("pelvis"), _) => f.clusters.entry(("pelvis", None)).or_default().push(name),
            (Some(seg), Some(s)) => f.clusters.entry((seg, Some(s))).or_default().push(name),
            _ => f.unplaced.push(name),
        }
    }
    // With a walk: a marker no name places joins the segment it moves rigidly with (its
    // distances to that segment's markers steadiest, spread under 10 mm).
    if let Some(w) = walk {
        let track = |n: &str| w.markers.iter().find(|m| m.name == n).map(|m| m.positions.as_slice());
        let mut still = Vec::new();
        for name in std::mem::take(&mut f.unplaced) {
            let Some(t) = track(&name) else {
                still.push(name);
                continue;
            };
            let mut best: Option<((&'static str, Option<SideKey>), f64)> = None;
            for (key, members) in &segment_members(&f) {
                let spreads: Vec<f64> = members
                    .iter()
                    .filter_map(|m| track(m))
                    .filter_map(|o| distance_spread(t, o).map(|x| x.1))
                    .collect();
                if spreads.len() >= 2 {
                    let worst = spreads.iter().copied().fold(0.0, f64::max);
                    if worst < 0.010 && best.is_none_or(|b| worst < b.1) {
                        best = Some((*key, worst));
                    }
                }
            }
            match best {
                Some((key, _)) => f.clusters.entry(key).or_default().push(name),
                None => still.push(name),
            }
        }
        f.unplaced = still;
    }
    f
}

/// Every segment's recognised markers: its cluster and the landmarks on it (for telling by
/// co-motion which segment an unnamed marker is on).
fn segment_members(f: &Found) -> BTreeMap<(&'static str, Option<SideKey>), Vec<String>> {
    let mut out = f.clusters.clone();
    for ((role, side), name) in &f.roles {
        let seg = match role {
            Role::Asis | Role::Psis | Role::Sacrum => "pelvis",
            Role::LateralKnee | Role::MedialKnee | Role::ThighWand | Role::ThighWandFront | Role::ThighWandBack => {
                "thigh"
            }
            Role::LateralAnkle | Role::MedialAnkle | Role::TibiaWand | Role::TibiaWandFront | Role::TibiaWandBack => {
                "shank"
            }
            Role::Heel | Role::Toe | Role::FirstMetatarsal | Role::FifthMetatarsal => "foot",
        };
        let side = if seg == "pelvis" { None } else { *side };
        out.entry((seg, side)).or_default().push(name.clone());
    }
    out
}

/// A TOML basic string.
fn q(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn list(items: &[String]) -> String {
    format!("[{}]", items.iter().map(|s| q(s)).collect::<Vec<_>>().join(", "))
}

/// What `protocol new` made: the protocol text, what it placed and what it could not.
#[derive(Debug, Clone)]
pub struct Generated {
    pub toml: String,
    pub placed: Vec<String>,
    pub not_placed: Vec<String>,
}

/// The protocol being written.
#[derive(Debug, Default)]
struct Draft {
    landmarks: Vec<(String, String)>,
    segments: Vec<(String, String)>,
    markers: BTreeMap<String, String>,
    feet: [Vec<String>; 2],
    placed: Vec<String>,
    not_placed: Vec<String>,
    /// A hip, knee, ankle or foot could not be placed.
    missing: bool,
}

/// What the generator reads from: the recognised markers, the static, the walk.
struct Cx<'a> {
    f: &'a Found,
    stat: &'a MarkerData,
    walk: Option<&'a MarkerData>,
}

impl Cx<'_> {
    fn role(&self, r: Role, s: Option<SideKey>) -> Option<String> {
        self.f.roles.get(&(r, s)).cloned()
    }
    /// The walk keeps this marker (every marker without a walk).
    fn in_walk(&self, m: &str) -> bool {
        self.walk.is_none_or(|w| w.markers.iter().any(|t| t.name == m))
    }
}

/// The kind of marker set, which picks the hip and knee recipes.
#[derive(Debug, Clone, Copy)]
struct SetKind {
    /// Plug-in Gait: wands and lateral markers only.
    pig: bool,
    /// CGM2.x: the Plug-in Gait set with thigh and tibia clusters (THAP/THAD, TIAP/TIAD):
    /// Hara hips, the chord centres calibrated on the static and carried by the clusters.
    cgm2: bool,
    /// Codamotion's wand pairs.
    wand_pairs: bool,
}

impl SetKind {
    fn of(cx: &Cx) -> SetKind {
        let (right, left) = (Some(SideKey::Right), Some(SideKey::Left));
        let medial = [right, left]
            .iter()
            .any(|&s| cx.role(Role::MedialKnee, s).is_some() || cx.role(Role::MedialAnkle, s).is_some());
        let wands = [right, left]
            .iter()
            .all(|&s| cx.role(Role::ThighWand, s).is_some() && cx.role(Role::TibiaWand, s).is_some());
        let wand_pairs = [right, left]
            .iter()
            .all(|&s| cx.role(Role::ThighWandFront, s).is_some() && cx.role(Role::TibiaWandFront, s).is_some());
        let pig = wands && !medial;
        let cgm2 = pig
            && [right, left].iter().all(|&s| {
                cx.f.clusters.get(&("thigh", s)).is_some_and(|c| c.len() >= 2)
                    && cx.f.clusters.get(&("shank", s)).is_some_and(|c| c.len() >= 2)
            });
        SetKind { pig, cgm2, wand_pairs }
    }
    fn hip(self) -> &'static str {
        if self.cgm2 {
            "hara"
        } else if self.pig {
            "davis"
        } else {
            "harrington"
        }
    }
}

/// The pelvis' ASIS pair and PSIS pair (or sacrum).
fn pelvis_markers(cx: &Cx) -> Result<([String; 2], Vec<String>)> {
    let (right, left) = (Some(SideKey::Right), Some(SideKey::Left));
    let asis = match (cx.role(Role::Asis, right), cx.role(Role::Asis, left)) {
        (Some(a), Some(b)) => [a, b],
        _ => {
            return Err(Error::Trial(
                "protocol new: no right and left ASIS markers recognised (RASI, R_ASIS, R.ASIS, asis_r …): the pelvis cannot be placed".into(),
            ));
        }
    };
    let psis = match (
        cx.role(Role::Psis, right),
        cx.role(Role::Psis, left),
        cx.role(Role::Sacrum, None),
    ) {
        (Some(a), Some(b), _) => vec![a, b],
        (_, _, Some(s)) => vec![s],
        _ => {
            return Err(Error::Trial(
                "protocol new: no PSIS pair or sacrum marker recognised (RPSI, R.PSIS, SACR, V.Sacral …): the pelvis cannot be placed".into(),
            ));
        }
    };
    Ok((asis, psis))
}

/// The pelvis segment and the hip centres.
fn hips(cx: &Cx, d: &mut Draft, asis: &[String; 2], psis: &[String], kind: SetKind) {
    for m in asis.iter().chain(psis) {
        d.markers.insert(m.clone(), "pelvis".into());
    }
    for m in cx.f.clusters.get(&("pelvis", None)).into_iter().flatten() {
        d.markers.insert(m.clone(), "pelvis".into());
    }
    d.landmarks
        .push(("MID_ASIS".into(), format!("{{ midpoint = {} }}", list(asis))));
    for (s, word) in [(SideKey::Right, "right"), (SideKey::Left, "left")] {
        d.landmarks.push((
            format!("{}_HJC", s.letter()),
            format!(
                "{{ hip = {}, side = {}, asis = {}, psis = {} }}",
                q(kind.hip()),
                q(word),
                list(asis),
                list(psis)
            ),
        ));
    }
    d.placed.push(format!(
        "hip centres: {} from {}",
        if kind.cgm2 {
            "Hara (CGM2 set: Plug-in Gait markers with thigh and tibia clusters)"
        } else if kind.pig {
            "Davis (Plug-in Gait set)"
        } else {
            "Harrington"
        },
        asis.iter().chain(psis).cloned().collect::<Vec<_>>().join(", ")
    ));
    d.landmarks.push((
        "BACK".into(),
        "{ offset = [-0.05, 0.185, 0.0], from = \"MID_ASIS\", segment = \"pelvis\" }".into(),
    ));
    d.segments.push((
        "pelvis".into(),
        format!(
            "frame = {{ pelvis = {{ asis = {}, psis = {} }} }}\nlength = [\"R_HJC\", \"L_HJC\"]\nreference_length_m = 0.188",
            list(asis),
            list(psis)
        ),
    ));
}

/// One lower-limb joint of the knee/ankle table below.
struct JointSpec {
    joint: &'static str,
    lat_role: Role,
    med_role: Role,
    wand_role: Role,
    pair_roles: [Role; 2],
    seg: &'static str,
    proximal: &'static str,
    width: &'static str,
}

const LEG_JOINTS: [JointSpec; 2] = [
    JointSpec {
        joint: "KJC",
        lat_role: Role::LateralKnee,
        med_role: Role::MedialKnee,
        wand_role: Role::ThighWand,
        pair_roles: [Role::ThighWandFront, Role::ThighWandBack],
        seg: "thigh",
        proximal: "HJC",
        width: "knee",
    },
    JointSpec {
        joint: "AJC",
        lat_role: Role::LateralAnkle,
        med_role: Role::MedialAnkle,
        wand_role: Role::TibiaWand,
        pair_roles: [Role::TibiaWandFront, Role::TibiaWandBack],
        seg: "shank",
        proximal: "KJC",
        width: "ankle",
    },
];

/// A wand pair in the segment's lateral plane with the lateral marker `a` (Codamotion): a
/// point 100 mm lateral along that plane's normal stands for Plug-in Gait's wand (the marker
/// order makes the normal lateral on each side). Its landmark name and the pair.
fn wand_pair(cx: &Cx, d: &mut Draft, s: SideKey, spec: &JointSpec, a: &str) -> Option<(String, [String; 2])> {
    let side = Some(s);
    let (front, back) = (cx.role(spec.pair_roles[0], side)?, cx.role(spec.pair_roles[1], side)?);
    let n = format!("{}_{}_WAND", s.letter(), spec.seg.to_ascii_uppercase());
    let order = if s == SideKey::Right {
        [a, front.as_str(), back.as_str()]
    } else {
        [a, back.as_str(), front.as_str()]
    };
    d.landmarks.push((
        n.clone(),
        format!(
            "{{ normal = [{}, {}, {}], distance = 0.1 }}",
            q(order[0]),
            q(order[1]),
            q(order[2])
        ),
    ));
    Some((n, [front, back]))
}

/// A knee or ankle centre and the thigh or shank frame of one side.
fn leg_joint(cx: &Cx, d: &mut Draft, s: SideKey, spec: &JointSpec, kind: SetKind) {
    let side = Some(s);
    let (l, word) = (s.letter(), if s == SideKey::Right { "right" } else { "left" });
    let JointSpec {
        joint,
        lat_role,
        med_role,
        wand_role,
        pair_roles: _,
        seg,
        proximal,
        width,
    } = *spec;
    let centre = format!("{l}_{joint}");
    let mut cluster: Vec<String> = cx.f.clusters.get(&(seg, side)).cloned().unwrap_or_default();
    let lat = cx.role(lat_role, side);
    let med = cx.role(med_role, side);
    let mut wand = cx.role(wand_role, side);
    if wand.is_none()
        && let Some(a) = &lat
        && let Some((n, pair)) = wand_pair(cx, d, s, spec, a)
    {
        cluster.extend(pair);
        wand = Some(n);
    }
    // The segment's markers that the walk keeps (its technical cluster).
    let mut carriers: Vec<String> = cluster.iter().filter(|m| cx.in_walk(m)).cloned().collect();
    if let Some(w) = &wand
        && cx.in_walk(w)
        && cx.stat.index(w).is_some()
    {
        carriers.push(w.clone());
    }
    // A technical cluster (three markers besides the landmarks) carries both
    // landmarks, calibrated on the static (CAST: a lateral marker also worn in the
    // walk sits differently on the skin there); otherwise the lateral marker is
    // used as it is and carries the medial one with the segment's others.
    let cast = carriers.len() >= 3;
    let carried = |m: &String, landmarks: &mut Vec<(String, String)>, tag: &str| -> Option<String> {
        if cx.in_walk(m) && !cast && (tag == "LAT" || cx.walk.is_some()) {
            return Some(m.clone());
        }
        let mut c = carriers.clone();
        if let Some(x) = &lat
            && cx.in_walk(x)
            && x != m
            && !cast
            && !c.contains(x)
        {
            c.push(x.clone());
        }
        if c.len() < 3 {
            return None;
        }
        let n = format!("{l}_{joint}_{tag}");
        landmarks.push((n.clone(), format!("{{ cluster = {}, static = {} }}", list(&c), q(m))));
        Some(n)
    };
    let (right_axis, how) = match (&lat, &med) {
        (Some(a), Some(b)) => {
            let (Some(pa), Some(pb)) = (carried(a, &mut d.landmarks, "LAT"), carried(b, &mut d.landmarks, "MED"))
            else {
                d.not_placed.push(format!(
                    "{word} {width} centre: {b} (or {a}) is not in the walk and the {seg} has fewer than three markers to carry it"
                ));
                d.missing = true;
                return;
            };
            d.landmarks
                .push((centre.clone(), format!("{{ midpoint = [{}, {}] }}", q(&pa), q(&pb))));
            let axis = if s == SideKey::Right {
                [pb.clone(), pa.clone()]
            } else {
                [pa.clone(), pb.clone()]
            };
            (axis, format!("midpoint of {a} and {b}"))
        }
        (Some(a), None) if wand.is_some() => {
            let w = wand.clone().unwrap_or_default();
            let chord = format!(
                "{{ chord = {}, proximal = \"{l}_{proximal}\", plane = {}, joint_width = {}, side = {} }}",
                q(a),
                q(&w),
                q(width),
                q(word)
            );
            // CGM2: the chord on the static, the centre and the lateral marker carried
            // by the wand, the cluster and the lateral marker.
            let lateral = if kind.cgm2 {
                let mut c = vec![w.clone()];
                c.extend(cluster.iter().filter(|m| cx.in_walk(m)).cloned());
                c.push(a.clone());
                d.landmarks.push((format!("{centre}_CHORD"), chord));
                d.landmarks.push((
                    centre.clone(),
                    format!(
                        "{{ cluster = {}, static = {} }}",
                        list(&c),
                        q(&format!("{centre}_CHORD"))
                    ),
                ));
                let t = format!("{l}_{joint}_LAT_T");
                d.landmarks
                    .push((t.clone(), format!("{{ cluster = {}, static = {} }}", list(&c), q(a))));
                t
            } else {
                d.landmarks.push((centre.clone(), chord));
                a.clone()
            };
            let axis = if s == SideKey::Right {
                [centre.clone(), lateral]
            } else {
                [lateral, centre.clone()]
            };
            (
                axis,
                format!("chord function from {a} and the wand {w} ({width} width)"),
            )
        }
        _ => {
            d.not_placed.push(format!(
                "{word} {width} centre: no lateral and medial {} markers, nor a lateral one with a wand",
                if width == "knee" { "epicondyle" } else { "malleolus" }
            ));
            d.missing = true;
            return;
        }
    };
    d.placed.push(format!("{word} {width} centre: {how}"));
    let seg_key = s.seg(seg);
    d.segments.push((
        seg_key.clone(),
        format!(
            "frame = {{ long_y = [\"{l}_{proximal}\", {}], right = {} }}\nlength = [\"{l}_{proximal}\", {}]",
            q(&centre),
            list(&right_axis),
            q(&centre)
        ),
    ));
    for m in cluster.iter().chain(lat.iter()).chain(wand.iter()) {
        if cx.in_walk(m) && cx.stat.index(m).is_some() {
            d.markers.insert(m.clone(), seg_key.clone());
        }
    }
}

/// The foot segment and the plate-assignment markers of one side.
fn foot(cx: &Cx, d: &mut Draft, s: SideKey) {
    let side = Some(s);
    let (l, word) = (s.letter(), if s == SideKey::Right { "right" } else { "left" });
    // Foot.
    let heel = cx.role(Role::Heel, side);
    let toe = cx.role(Role::Toe, side);
    let (m1, m5) = (
        cx.role(Role::FirstMetatarsal, side),
        cx.role(Role::FifthMetatarsal, side),
    );
    let toe_point = match (&toe, &m1, &m5) {
        (Some(t), _, _) => Some(t.clone()),
        (None, Some(a), Some(b)) => {
            d.landmarks
                .push((format!("{l}_TOE"), format!("{{ midpoint = [{}, {}] }}", q(a), q(b))));
            Some(format!("{l}_TOE"))
        }
        (None, Some(a), None) => Some(a.clone()),
        _ => None,
    };
    match (&heel, &toe_point) {
        (Some(h), Some(t)) => {
            d.segments.push((
                s.seg("foot"),
                format!(
                    "frame = {{ long_x = [{}, {}], right_axis_of = {} }}\nlength = [{}, {}]\nreference_length_m = 0.200",
                    q(h),
                    q(t),
                    q(&s.seg("shank")),
                    q(h),
                    q(t)
                ),
            ));
            d.placed.push(format!("{word} foot: {h} to {t}"));
        }
        // No heel marker (Plug-in Gait's reduced set): the foot from the ankle centre to
        // the toe, its flexion axis from the shank.
        (None, Some(t)) => {
            d.segments.push((
                s.seg("foot"),
                format!(
                    "frame = {{ long_x = [\"{l}_AJC\", {}], right_axis_of = {} }}\nlength = [\"{l}_AJC\", {}]",
                    q(t),
                    q(&s.seg("shank")),
                    q(t)
                ),
            ));
            d.placed
                .push(format!("{word} foot: ankle centre to {t} (no heel marker)"));
        }
        _ => {
            d.not_placed.push(format!("{word} foot: no toe or metatarsal marker"));
            d.missing = true;
        }
    }
    let foot_markers: Vec<String> = heel
        .iter()
        .chain(toe.iter())
        .chain(m1.iter())
        .chain(m5.iter())
        .chain(cx.f.clusters.get(&("foot", side)).into_iter().flatten())
        .filter(|m| cx.in_walk(m))
        .cloned()
        .collect();
    for m in &foot_markers {
        d.markers.insert(m.clone(), s.seg("foot"));
    }
    let mut fm = foot_markers.clone();
    if let Some(a) = cx.role(Role::LateralAnkle, side).filter(|a| cx.in_walk(a)) {
        fm.push(a);
    }
    d.feet[if s == SideKey::Right { 0 } else { 1 }] = fm;
}

/// The protocol's text.
fn render(name: &str, d: &Draft, kind: SetKind, with_walk: bool) -> String {
    // The text.
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Written by `gaitlab protocol new` (gaitlab {}) from the static trial's marker names{}.",
        env!("CARGO_PKG_VERSION"),
        if with_walk { " and the walk's" } else { "" }
    );
    t.push_str("# Read it, and correct what the names misled: every landmark below says how it is obtained.\n");
    for p in &d.placed {
        let _ = writeln!(t, "#   {p}");
    }
    for p in &d.not_placed {
        let _ = writeln!(t, "#   not placed: {p}");
    }
    let _ = writeln!(t, "name = {}", q(name));
    let _ = writeln!(
        t,
        "description = {}",
        q(&format!(
            "generated: {} hips, {} knees and ankles; trunk locked to the pelvis",
            kind.hip(),
            if kind.cgm2 {
                "cluster-carried chord-function"
            } else if kind.pig {
                "chord-function"
            } else {
                "landmark-midpoint"
            }
        ))
    );
    if kind.pig || kind.wand_pairs {
        t.push_str("\n# A Plug-in Gait set defines its joint axes by its wands: gaitlab's corrections off.\n[kinematics]\nknee_axis_correction = false\nstatic_alignment = false\n");
        // Plug-in Gait (CGM1) turns its chord centres by the wand rotation offsets; CGM2.x
        // computes its offsets for its cluster method.
        if kind.pig && !kind.cgm2 {
            t.push_str("wand_rotation_offsets = true\n");
        }
    }
    t.push_str("\n[landmarks]\n");
    for (n, v) in &d.landmarks {
        let _ = writeln!(t, "{n} = {v}");
    }
    for (k, v) in &d.segments {
        let _ = writeln!(t, "\n[segments.{k}]\n{v}");
    }
    for s in [
        "thorax",
        "r_upper_arm",
        "l_upper_arm",
        "r_forearm",
        "l_forearm",
        "r_hand",
        "l_hand",
        "neck",
        "head",
    ] {
        let _ = writeln!(t, "\n[segments.{s}]\nlocked = true");
    }
    t.push_str("\n[joints]\nr_ankle = \"R_AJC\"\nl_ankle = \"L_AJC\"\nr_knee = \"R_KJC\"\nl_knee = \"L_KJC\"\nr_hip = \"R_HJC\"\nl_hip = \"L_HJC\"\nback = \"BACK\"\n");
    let _ = writeln!(t, "\n[feet]\nright = {}\nleft = {}", list(&d.feet[0]), list(&d.feet[1]));
    t.push_str("\n[markers]\n");
    for (m, s) in &d.markers {
        let _ = writeln!(t, "{} = {}", q(m), q(s));
    }
    t
}

/// Write a protocol named `name` for the markers of `stat` (and `walk`).
pub fn generate(name: &str, stat: &MarkerData, walk: Option<&MarkerData>) -> Result<Generated> {
    let f = recognise(stat, walk);
    let cx = Cx { f: &f, stat, walk };
    let mut d = Draft::default();
    let (asis, psis) = pelvis_markers(&cx)?;
    let kind = SetKind::of(&cx);
    hips(&cx, &mut d, &asis, &psis, kind);
    for s in [SideKey::Right, SideKey::Left] {
        for spec in &LEG_JOINTS {
            leg_joint(&cx, &mut d, s, spec, kind);
        }
        foot(&cx, &mut d, s);
    }
    if !f.unplaced.is_empty() {
        d.not_placed.push(format!(
            "markers on no segment (upper body, or names and motion that place them nowhere; the trunk, head and arms are locked to the pelvis): {}",
            f.unplaced.join(" ")
        ));
    }
    if d.missing {
        return Err(Error::Trial(format!(
            "protocol new: the lower limbs cannot be placed — {}",
            d.not_placed.join("; ")
        )));
    }
    let toml = render(name, &d, kind, walk.is_some());
    Ok(Generated {
        toml,
        placed: d.placed,
        not_placed: d.not_placed,
    })
}

/// `protocol new` on files: the static's (and walk's) markers read, the protocol generated,
/// parsed back and checked against the walk (every marker it needs is there).
pub fn from_files(
    static_path: &std::path::Path,
    walk_path: Option<&std::path::Path>,
    name: &str,
    tables: &crate::model::ModelTables,
) -> Result<Generated> {
    let read = |p: &std::path::Path| -> Result<MarkerData> {
        let t = crate::trial::load_trial(&crate::trial::TrialSource::resolve(p)?, &Default::default())?;
        if t.markers.markers.is_empty() {
            return Err(Error::Trial(format!("{}: no markers", p.display())));
        }
        Ok(t.markers)
    };
    let stat = read(static_path)?;
    let walk = walk_path.map(read).transpose()?;
    let g = generate(name, &stat, walk.as_ref())?;
    let p = super::Protocol::parse(std::path::Path::new(&format!("{name}.toml")), &g.toml, tables).map_err(|e| {
        Error::Trial(format!(
            "protocol new: the generated protocol does not load ({e}); please report this"
        ))
    })?;
    if let Some(w) = &walk {
        let (_, missing) = p.missing_from(|c| w.index(c).is_some());
        if !missing.is_empty() {
            return Err(Error::Trial(format!(
                "protocol new: the walk lacks marker(s) {} the generated protocol needs",
                missing.join(", ")
            )));
        }
    }
    Ok(g)
}

/// Write a generated protocol (temporary file, then rename).
pub fn write(path: &std::path::Path, g: &Generated) -> Result<()> {
    crate::io::atomic_write(path, g.toml.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_of_every_convention_split_into_side_and_body() {
        for (name, side, body) in [
            ("RASI", Some(Side::Right), "ASI"),
            ("R_ASIS", Some(Side::Right), "ASIS"),
            ("R.ASIS", Some(Side::Right), "ASIS"),
            ("RIGHT_ASIS", Some(Side::Right), "ASIS"),
            ("RASIS", Some(Side::Right), "ASIS"),
            ("asis_r", Some(Side::Right), "ASIS"),
            ("L_IAS", Some(Side::Left), "IAS"),
            ("R.Knee.Lat", Some(Side::Right), "KNEELAT"),
            ("A22:LKNE", Some(Side::Left), "KNE"),
            ("LeftHeel", Some(Side::Left), "HEEL"),
            ("V.Sacral", None, "VSACRAL"),
            ("SACR", None, "SACR"),
            ("RTH1", Some(Side::Right), "TH1"),
        ] {
            let p = split_name(name);
            assert_eq!((p.side, p.body.as_str()), (side, body), "{name}");
        }
        assert_eq!(role_of(&split_name("R.Knee.Med").body), Some(Role::MedialKnee));
        assert_eq!(role_of(&split_name("RMFC").body), Some(Role::MedialKnee));
        assert_eq!(role_of(&split_name("L.Ankle").body), Some(Role::LateralAnkle));
        assert_eq!(segment_hint(&split_name("R.Thigh.Front").body), Some("thigh"));
        assert_eq!(segment_hint(&split_name("RTIAP").body), Some("shank"));
    }
}
