"""Assembly of the finite-element model of a case: sparse M and K, electrodes, clamped end.

Sign conventions (owned here, used everywhere downstream):

* x from the clamp to the free tip, z up; w (transverse displacement) and forces are positive along +z.
* A patch's voltage phi is the potential of its upper electrode minus that of its lower one.  A patch poled up
  (+z) with e31 < 0 (PZT) extends along x under positive phi; on the top face that bends the beam down.
* Equations of motion with every sensor open-circuit and every actuator voltage-driven (paper Eqs. 3-5)::

      M q'' + K q = F - sum_actuators g_a phi_a,       phi_s = c_s^T q   (each sensor)

  K includes the open-circuit stiffening of the sensors (the condensation of Eq. 5); ``K_short`` is the stiffness
  with every electrode short-circuited.  The charge onto the upper electrode of a short-circuited patch is
  Q = -g^T q, so reciprocity reads  w_tip / phi_a = Q_a / F_tip  (both -e_tip^T K^-1 g_a).
* Sensor electrodes: ``element-average`` condenses each element's potential on its own (open circuit per
  element, K += sum_e g_e g_e^T / C_e) and averages them, length-weighted (the paper's avg(.) of Eq. 11);
  ``equipotential`` shares one potential over the electrode (K += G G^T / C with G = sum g_e, C = sum C_e).

DoFs: node n's DoF j (0 u0, 1 w0, 2 theta_bottom, 3 theta_core, 4 theta_top) is free unless clamped (node 0) or a
face rotation with no face on either side of the node; ``dof_index[n, j]`` gives its index in q or -1.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .case import Case
from .element import NDOF_NODE, TH_BOT, TH_TOP, W0, Layer, element_matrices
from .materials import LayerConstants, layer_reductions, reduce_to_beam


@dataclass(frozen=True)
class Electrode:
    """One patch's electrode in the assembled model.

    Parameters
    ----------
    name : str
        The patch's name in the case.
    role : str
        ``"actuator"`` or ``"sensor"``.
    electrode : str
        How a sensor's potential is formed: ``"element-average"`` or ``"equipotential"`` (module docstring).
    g : numpy.ndarray
        (n_dof,) the coupling vector: the force on the structure is -g phi.
    c : numpy.ndarray
        (n_dof,) the sensing row: open-circuit voltage phi = c @ q; zero for an actuator.
    capacitance : float
        The clamped capacitance of the patch [F].
    elements : numpy.ndarray
        The indices of the elements the patch covers.
    """

    name: str
    role: str
    electrode: str
    g: np.ndarray
    c: np.ndarray
    capacitance: float
    elements: np.ndarray


@dataclass(frozen=True)
class FEModel:
    """The assembled model: free-DoF matrices and the electrodes (the module docstring has the conventions).

    Parameters
    ----------
    x_nodes : numpy.ndarray
        (n_nodes,) node positions from the clamp [m].
    dof_index : numpy.ndarray
        (n_nodes, 5) index in q of node n's DoF j, -1 where not free.
    M : scipy.sparse.csc_matrix
        Mass matrix on the free DoFs.
    K : scipy.sparse.csc_matrix
        Stiffness with every sensor open-circuit (their electric stiffening condensed in).
    K_short : scipy.sparse.csc_matrix
        Stiffness with every electrode short-circuited.
    electrodes : tuple of Electrode
        The patches' electrodes, in the case's order.
    """

    x_nodes: np.ndarray
    dof_index: np.ndarray
    M: sp.csc_matrix
    K: sp.csc_matrix
    K_short: sp.csc_matrix
    electrodes: tuple

    @property
    def n_dof(self) -> int:
        """The number of free DoFs (the size of q)."""
        return self.M.shape[0]

    def electrode(self, role: str) -> Electrode:
        """The one electrode with ``role``.

        Parameters
        ----------
        role : str
            ``"actuator"`` or ``"sensor"``.

        Returns
        -------
        Electrode
            The electrode.

        Raises
        ------
        InputError
            When the model has none or several with that role.
        """
        found = [e for e in self.electrodes if e.role == role]
        if len(found) != 1:
            raise InputError(f"the model has {len(found)} electrodes with role '{role}'; this needs exactly one")
        return found[0]

    def force_vector(self, node: int = -1) -> np.ndarray:
        """Unit transverse force (+z, 1 N) at a node.

        Parameters
        ----------
        node : int, optional
            The node's index (Python indexing); default the free tip, -1.

        Returns
        -------
        numpy.ndarray
            (n_dof,) the force vector.
        """
        idx = self.dof_index[node, W0]
        if idx < 0:
            raise InputError(f"node {node} has no free transverse DoF (clamped)")
        f = np.zeros(self.n_dof)
        f[idx] = 1.0
        return f

    def transverse_dofs(self) -> np.ndarray:
        """Indices in q of w0 at every free node.

        Returns
        -------
        numpy.ndarray
            The indices, from the clamp to the tip.
        """
        idx = self.dof_index[:, W0]
        return idx[idx >= 0]


def _on_support(block: np.ndarray, sup: np.ndarray, n: int) -> sp.csc_matrix:
    """The n x n sparse matrix holding ``block`` on rows and columns ``sup``."""
    r, c = np.meshgrid(sup, sup, indexing="ij")
    return sp.csc_matrix((block.ravel(), (r.ravel(), c.ravel())), shape=(n, n))


def _layers_of_elements(case: Case, x_mid: np.ndarray):
    """For each element, the index of the patch on the top and on the bottom face (-1 where none)."""
    top = np.full(x_mid.size, -1)
    bot = np.full(x_mid.size, -1)
    for i, p in enumerate(case.patches):
        inside = (x_mid > p.start) & (x_mid < p.end)
        (top if p.face == "top" else bot)[inside] = i
    return top, bot


# The model's memory, estimated from the mesh before anything is assembled (measured peak RSS of build(): 171 MB
# at 2e4 elements and 596 MB at 1e5 with the paper's two patches, 5.3 kB an element above the interpreter's
# ~70 MB; 468 MB at 4000 elements with 1600 one-element patches: each patch keeps two dense vectors of n_dof
# doubles, 16 B x n_dof). The bound is the smaller of MAX_MODEL_BYTES and the machine's available memory.
MODEL_BASE_BYTES = 100e6
MODEL_BYTES_PER_ELEMENT = 6.0e3
MAX_MODEL_BYTES = 16e9


def model_memory_bytes(case: Case) -> float:
    """An upper estimate of the memory [B] that building ``case``'s model takes.

    From the constants above (MODEL_BASE_BYTES, MODEL_BYTES_PER_ELEMENT, 16 B per degree of freedom and patch).

    Parameters
    ----------
    case : Case
        The case whose mesh and patches are counted.

    Returns
    -------
    float
        The estimate [B].
    """
    ne = case.elements
    le = case.length / ne
    covered = sum(int(round(p.length / le)) + 1 for p in case.patches)
    n_dof = 3.0 * ne + 2.0 * min(covered, 2 * (ne + 1))  # u0, w0, theta per node; a face rotation where patched
    return MODEL_BASE_BYTES + MODEL_BYTES_PER_ELEMENT * ne + 16.0 * n_dof * len(case.patches)


def available_memory_bytes() -> float:
    """MemAvailable of /proc/meminfo [B], or inf where there is none (not Linux).

    Returns
    -------
    float
        The available memory [B]; inf where /proc/meminfo has none.
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return float("inf")


def check_memory(case: Case) -> float:
    """The estimate of model_memory_bytes, checked against the bound.

    The bound is the smaller of MAX_MODEL_BYTES and the machine's available memory.

    Parameters
    ----------
    case : Case
        The case to build.

    Returns
    -------
    float
        The estimate of :func:`model_memory_bytes` [B].

    Raises
    ------
    InputError
        Naming the mesh, when the estimate is above the bound.
    """
    need = model_memory_bytes(case)
    avail = available_memory_bytes()
    bound = min(MAX_MODEL_BYTES, avail)
    if need > bound:
        why = (f"the bound of {MAX_MODEL_BYTES / 1e9:g} GB" if bound == MAX_MODEL_BYTES
               else f"the {avail / 1e9:.3g} GB this machine has available")
        raise InputError(f"case field 'mesh.elements' = {case.elements} with {len(case.patches)} patches: the model "
                         f"would take about {need / 1e9:.3g} GB ({MODEL_BYTES_PER_ELEMENT / 1e3:g} kB an element, "
                         f"16 B per degree of freedom and patch), above {why}; use fewer elements or patches")
    return need


def _scaled(layer: LayerConstants, scale: float) -> LayerConstants:
    """A patch's constants with its coupling scale on e31 and e15 (stiffness and permittivity kept): the
    case's ``coupling_scale``, 1 for the data sheet's patch."""
    return layer if scale == 1.0 else replace(layer, e31=layer.e31 * scale, e15=layer.e15 * scale)


def assemble(case: Case) -> FEModel:
    """Assemble the FE model of a case (sparse; cost linear in the number of elements).

    Refused before any work when its memory estimate (:func:`check_memory`) is above the bound.

    Parameters
    ----------
    case : Case
        The validated case.

    Returns
    -------
    FEModel
        The free-DoF matrices and the electrodes.
    """
    check_memory(case)
    ne = case.elements
    x = np.linspace(0.0, case.length, ne + 1)
    le = case.length / ne
    x_mid = 0.5 * (x[:-1] + x[1:])
    top_of, bot_of = _layers_of_elements(case, x_mid)

    core_red, face_red = layer_reductions(case.reduction)
    core = Layer(reduce_to_beam(case.core_material, core_red), case.core_thickness)
    patch_layers = [Layer(_scaled(reduce_to_beam(p.material, face_red), p.coupling_scale), p.thickness,
                          1.0 if p.poling == "up" else -1.0)
                    for p in case.patches]

    # Elements differ only by which patches they carry: compute each kind once (a few kinds, any mesh size).
    kinds = {}
    for t, bt in set(zip(top_of.tolist(), bot_of.tolist())):
        kinds[(t, bt)] = element_matrices(le, case.width, core,
                                          patch_layers[t] if t >= 0 else None,
                                          patch_layers[bt] if bt >= 0 else None, case.shear_correction)

    # Free DoFs: clamp node 0; drop face rotations at nodes that no element with that face touches.
    active = np.ones((ne + 1, NDOF_NODE), dtype=bool)
    for face_dof, of in ((TH_TOP, top_of), (TH_BOT, bot_of)):
        has = of >= 0
        touched = np.zeros(ne + 1, dtype=bool)
        touched[:-1] |= has
        touched[1:] |= has
        active[:, face_dof] = touched
    active[0, :] = False
    dof_index = np.full((ne + 1, NDOF_NODE), -1)
    dof_index[active] = np.arange(int(active.sum()))
    n = int(active.sum())

    # Global (possibly -1) index of each element's 10 DoFs.
    full = np.concatenate([dof_index[:-1], dof_index[1:]], axis=1)

    key = list(zip(top_of.tolist(), bot_of.tolist()))
    Ke = np.stack([kinds[k].K for k in key])
    Me = np.stack([kinds[k].M for k in key])
    rows = np.repeat(full[:, :, None], 10, axis=2)
    cols = np.repeat(full[:, None, :], 10, axis=1)
    keep = (rows >= 0) & (cols >= 0)
    K = sp.coo_matrix((Ke[keep], (rows[keep], cols[keep])), shape=(n, n)).tocsc()
    M = sp.coo_matrix((Me[keep], (rows[keep], cols[keep])), shape=(n, n)).tocsc()
    # The element matrices' structural zeros (no u0-w0 coupling, ...) would be stored as explicit entries: drop
    # them, so that K_short has the same pattern as K (and the factorisation the same fill-reducing ordering).
    K.eliminate_zeros()
    M.eliminate_zeros()
    if case.tip_mass > 0.0:  # a point mass on the tip's transverse DoF (its rotary inertia neglected)
        tip = dof_index[-1, W0]
        M = (M + sp.csc_matrix(([case.tip_mass], ([tip], [tip])), shape=(n, n))).tocsc()
    K_short = K.copy()

    electrodes = []
    for i, p in enumerate(case.patches):
        els = np.flatnonzero((top_of if p.face == "top" else bot_of) == i)
        # Each element's coupling vector lives on its own 10 DoFs: keep it local (els x 10), never as an
        # els x n array (that, and the dense stiffening built from it, made the assembly quadratic in the mesh).
        g_loc = np.zeros((els.size, 2 * NDOF_NODE))
        C_e = np.zeros(els.size)
        for j, e in enumerate(els):
            em = kinds[key[e]]
            g_loc[j], C_e[j] = (em.g_top, em.C_top) if p.face == "top" else (em.g_bot, em.C_bot)
        idx = full[els]
        ok = idx >= 0
        g_loc = np.where(ok, g_loc, 0.0)
        idx = np.where(ok, idx, 0)
        G = np.zeros(n)
        np.add.at(G, idx, g_loc)
        C = C_e.sum()
        if p.role == "actuator":
            c = np.zeros(n)
        elif p.electrode == "equipotential":
            c = G / C
            # Rank one, on the support of G only: the elements' contributions cancel at the patch's interior nodes
            # (G is a pin force plus end moments), so the block is small.
            sup = np.flatnonzero(G)
            K = K + _on_support(np.outer(G[sup], G[sup]) / C, sup, n)
        else:
            c = np.zeros(n)
            np.add.at(c, idx, g_loc / C_e[:, None])
            c /= els.size  # equal elements: the length-weighted mean of the element potentials is the plain mean
            # sum_e g_e g_e^T / C_e, element by element (block-diagonal in the elements' DoFs).
            blocks = g_loc[:, :, None] * g_loc[:, None, :] / C_e[:, None, None]
            rr = np.repeat(idx[:, :, None], idx.shape[1], axis=2)
            cc = np.repeat(idx[:, None, :], idx.shape[1], axis=1)
            K = K + sp.coo_matrix((blocks.ravel(), (rr.ravel(), cc.ravel())), shape=(n, n)).tocsc()
        electrodes.append(Electrode(name=p.name, role=p.role, electrode=p.electrode if p.role == "sensor" else "driven",
                                    g=G, c=c, capacitance=float(C), elements=els))
    K = K.tocsc()
    K.eliminate_zeros()
    return FEModel(x_nodes=x, dof_index=dof_index, M=M, K=K, K_short=K_short, electrodes=tuple(electrodes))
