"""The patient and therapist Bayesian networks (Sect. 5.1): CPDs, questionnaire, learning,
compiled inference and BIF files."""

from caresser_gym.bn.cpd import check_cpd, normalise, smooth
from caresser_gym.bn.inference import (
    patient_outcome_table,
    query_patient,
    query_therapist,
    therapist_level_table,
)
from caresser_gym.bn.learning import (
    DEFAULT_ALPHA,
    DirichletBelief,
    blend,
    counts_from_log,
    dirichlet_posterior,
    fit_networks,
    from_counts,
    patient_counts,
    therapist_counts,
    update_bn_model,
)
from caresser_gym.bn.models import ATT, ES, PA, TAB, PatientModel, TherapistModel, state_names
from caresser_gym.bn.network import (
    from_network,
    load_bif,
    load_patient_bif,
    load_therapist_bif,
    patient_network,
    save_bif,
    therapist_network,
    to_network,
)
from caresser_gym.bn.questionnaire import Questionnaire, questionnaire_cpds

__all__ = [
    "ATT",
    "DEFAULT_ALPHA",
    "ES",
    "PA",
    "TAB",
    "DirichletBelief",
    "PatientModel",
    "Questionnaire",
    "TherapistModel",
    "blend",
    "check_cpd",
    "counts_from_log",
    "dirichlet_posterior",
    "fit_networks",
    "from_counts",
    "from_network",
    "load_bif",
    "load_patient_bif",
    "load_therapist_bif",
    "normalise",
    "patient_counts",
    "patient_network",
    "patient_outcome_table",
    "query_patient",
    "query_therapist",
    "questionnaire_cpds",
    "save_bif",
    "smooth",
    "state_names",
    "therapist_counts",
    "therapist_level_table",
    "therapist_network",
    "to_network",
    "update_bn_model",
]
