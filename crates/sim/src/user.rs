//! The simulated user: at each place she names one of its features, not
//! always the same way (paper, §2: "at different levels of abstraction, she
//! may use synonyms").

use rand::Rng;
use serde::{Deserialize, Serialize};

use semmap_core::semantics::ClassId;
use semmap_ontology::Ontology;

/// How the user words what she sees. At a place she picks one of its true
/// features uniformly; then the class she names is the feature itself, its
/// parent (`p_parent`; only if that parent is not a root, else the feature)
/// or one of its children (`p_child`, uniformly; the feature if it has
/// none); then the word is a synonym (`p_synonym`: a `skos:altLabel`/
/// `prefLabel` or an `rdfs:label` in another language, uniformly) or else
/// the class's English `rdfs:label`. The word list is the paper's "prepared
/// list that contains the labels for all classes".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UserModel {
    /// Probability of naming the feature's parent [0.1].
    pub p_parent: f64,
    /// Probability of naming a child of the feature [0.1].
    pub p_child: f64,
    /// Probability of a synonym instead of the English label [0.2].
    pub p_synonym: f64,
    /// Language the mapper resolves words in ["en"].
    pub lang: String,
}

impl Default for UserModel {
    fn default() -> Self {
        UserModel { p_parent: 0.1, p_child: 0.1, p_synonym: 0.2, lang: "en".into() }
    }
}

/// The classes features are drawn from: every class at depth ≥ 2 (below
/// the root and the top-level categories), as canonical IRIs, sorted.
/// Mostly concrete things such as Bakery or BusStop, but not only: in
/// `urban`, 13 of the 72 are categories with children (Shop, Restaurant,
/// Education, …), so a feature may be a category.
pub fn feature_classes(ontology: &Ontology) -> Vec<String> {
    let t = ontology.relations();
    let mut v: Vec<String> = (0..ontology.classes().len())
        .map(|i| ClassId(i as u32))
        .filter(|&c| t.depth(c) >= 2)
        .map(|c| ontology.class_iri(c).to_string())
        .collect();
    v.sort();
    v
}

/// One word for one of `features` (class ids), drawn by the model.
pub fn utter<R: Rng + ?Sized>(ontology: &Ontology, features: &[ClassId], model: &UserModel, rng: &mut R) -> String {
    let t = ontology.relations();
    let feature = features[rng.random_range(0..features.len())];
    let u: f64 = rng.random();
    let class = if u < model.p_parent {
        t.parents(feature).iter().copied().find(|&p| !t.is_root(p)).unwrap_or(feature)
    } else if u < model.p_parent + model.p_child {
        let children = t.children(feature);
        if children.is_empty() { feature } else { children[rng.random_range(0..children.len())] }
    } else {
        feature
    };
    let info = &ontology.classes()[class.index()];
    let mut synonyms: Vec<&str> = info.synonyms.iter().map(|(s, _)| s.as_str()).collect();
    synonyms.extend(info.labels.iter().filter(|(_, l)| l != &model.lang).map(|(s, _)| s.as_str()));
    if !synonyms.is_empty() && rng.random::<f64>() < model.p_synonym {
        synonyms[rng.random_range(0..synonyms.len())].to_string()
    } else {
        ontology.display_label(class, Some(&model.lang)).to_string()
    }
}
