"""flexcert.verify — the stability certificate, checked outside the solver."""

from .conditions import Condition, SENSES, check, definiteness_condition, float_tolerance
from .torque_loop import torque_loop_conditions, discrete_torque_loop_radius
from .region import Region, Box, RegionSamples, sample_region, evaluate_chunk, evaluate_samples, lmi_blocks, rest_rates, CHUNK_FIELDS
from .sdp import SDP_SOLVERS, SdpSolver, SolverStatus, canonical_status, sdp_solver, solve_problem
from .packed import SymmetricBatch, packed_size
from .lmi import (LMIResult, N_matrix, sample_margins, lowest_sample_margins, sample_pivots, solve_lmi, joint_space_lyapunov_bound,
                  scaling_matrix, lyapunov_solution, strict_backoff, lemma2_lmi, GAMMA_SLACK,
                  gamma_at_rest, rest_values)
from .spectra import (smallest_eigenvalues, largest_eigenvalues, eigenvalue_range, sample_pass, smallest_pivots,
                      lowest_samples, SCREEN_CANDIDATES)
from .coverage import CoverageResult, cover_box, coverage_weights, FLOAT_ERROR, WEIGHT_SLACK
from .exact import to_rational, exact_positive_definite, exact_ldl_pivots
from .implemented import (ImplementedCoverage, ImplementedSamples, LoopEnclosure, cover_implemented, implemented_samples,
                          largest_parameter_scaling, loop_margin)
from .statements import Formula, Statement, Scope
from .options import CertifyOptions
from .certificate import CERTIFICATE_FORMAT, Certificate, certify
from .design import DESIGN_TOLERANCE, TORQUE_GRID, DesignResult, DesignWidth, design, design_widths

__all__ = [
    "Condition", "SENSES", "check", "definiteness_condition", "float_tolerance",
    "torque_loop_conditions", "discrete_torque_loop_radius",
    "Region", "Box", "RegionSamples", "sample_region", "evaluate_chunk", "evaluate_samples", "lmi_blocks", "rest_rates", "CHUNK_FIELDS",
    "SDP_SOLVERS", "SdpSolver", "SolverStatus", "canonical_status", "sdp_solver", "solve_problem",
    "SymmetricBatch", "packed_size",
    "LMIResult", "N_matrix", "sample_margins", "lowest_sample_margins", "sample_pivots", "solve_lmi", "joint_space_lyapunov_bound",
    "scaling_matrix", "lyapunov_solution", "strict_backoff", "lemma2_lmi", "GAMMA_SLACK", "gamma_at_rest", "rest_values",
    "smallest_eigenvalues", "largest_eigenvalues", "eigenvalue_range", "sample_pass", "smallest_pivots",
    "lowest_samples", "SCREEN_CANDIDATES",
    "CoverageResult", "cover_box", "coverage_weights", "FLOAT_ERROR", "WEIGHT_SLACK",
    "to_rational", "exact_positive_definite", "exact_ldl_pivots",
    "ImplementedCoverage", "ImplementedSamples", "LoopEnclosure", "cover_implemented", "implemented_samples",
    "largest_parameter_scaling", "loop_margin",
    "Formula", "Statement", "Scope", "CertifyOptions",
    "CERTIFICATE_FORMAT", "Certificate", "certify",
    "DesignResult", "DesignWidth", "design", "design_widths", "DESIGN_TOLERANCE", "TORQUE_GRID",
]
