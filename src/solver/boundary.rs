//! Boundary conditions.
//!
//! - **Flyer–target interface**: two coincident node rows. A pair is *bonded* while the
//!   normal force it transmits is compressive: the two nodes then move as one node of
//!   the summed mass and force (the slide-line "tied" state of Wilkins 1964 and of
//!   Hallquist, Goudreau & Benson 1985, *CMAME* 51, 107, without sliding). When the force
//!   the flyer exerts on the target would pull it back (tension), the pair separates and
//!   each node moves with its own force; a separated pair that closes again re-bonds by a
//!   momentum-conserving (perfectly inelastic) collision. At t = 0 the flyer's nodes move
//!   at the impact velocity and the target's are at rest; the first update bonds them the
//!   same way. The kinetic energy lost in these node collisions is counted as
//!   `contact_dissipation` in the energy balance.
//! - **Free surfaces** (flyer rear, target rear): traction free — the nodes only see the
//!   forces of their own zones.
//! - **Lateral**: periodic (column `nx` is column 0's image) or symmetric (zero lateral
//!   velocity on both edge columns), see [`super::step::node_row`].

use super::mesh::{Layout, Node, Zone4};
use super::step::{advance_node, gather, Steps};

/// Update the two interface node rows; returns the kinetic energy dissipated in node
/// collisions during this step (J per unit depth). `zones` begins at zone row `zrow0`
/// and holds the two rows on either side of the interface.
pub fn interface_rows(
    l: &Layout,
    zones: &[Zone4],
    zrow0: usize,
    flyer_row: &mut [Node],
    target_row: &mut [Node],
    bonded: &mut [bool],
    s: Steps,
) -> f64 {
    let rf = l.nyf;
    let rt = l.nyf + 1;
    let mut lost = 0.0;
    let dtn = 0.5 * (s.prev + s.next);
    for i in 0..l.ncols() {
        let fix_x = !l.periodic && (i == 0 || i == l.nx);
        // A periodic strip's last column is column 0's image: its collisions are the same
        // collisions, counted once (as the kinetic energy counts the node once).
        let counted = if !l.periodic || i < l.nx { 1.0 } else { 0.0 };
        let (ffx, ffy) = gather(l, zones, zrow0, rf, i);
        let (ftx, fty) = gather(l, zones, zrow0, rt, i);
        let nf = &mut flyer_row[i];
        let nt = &mut target_row[i];
        if bonded[i] {
            let (mf, mt) = (nf.mass, nt.mass);
            let m = mf + mt;
            if nf.vx != nt.vx || nf.vy != nt.vy {
                // Inelastic merge (first step, or after re-contact).
                let vx = (mf * nf.vx + mt * nt.vx) / m;
                let vy = (mf * nf.vy + mt * nt.vy) / m;
                let ke0 = 0.5
                    * (mf * (nf.vx * nf.vx + nf.vy * nf.vy) + mt * (nt.vx * nt.vx + nt.vy * nt.vy));
                lost += counted * (ke0 - 0.5 * m * (vx * vx + vy * vy));
                nf.vx = vx;
                nt.vx = vx;
                nf.vy = vy;
                nt.vy = vy;
            }
            let ax = if fix_x { 0.0 } else { (ffx + ftx) / m };
            let ay = (ffy + fty) / m;
            // Normal force the flyer exerts on the target; negative is tension.
            let f_int = mt * ay - fty;
            if f_int >= 0.0 {
                for n in [&mut *nf, &mut *nt] {
                    n.vcx = n.vx + 0.5 * s.prev * ax;
                    n.vcy = n.vy + 0.5 * s.prev * ay;
                    n.vx += ax * dtn;
                    n.vy += ay * dtn;
                    n.x += n.vx * s.next;
                    n.y += n.vy * s.next;
                }
                continue;
            }
            bonded[i] = false;
        }
        advance_node(nf, ffx, ffy, fix_x, s);
        advance_node(nt, ftx, fty, fix_x, s);
        if nt.y < nf.y {
            // Re-contact: plastic collision, both nodes to the common position.
            let (mf, mt) = (nf.mass, nt.mass);
            let m = mf + mt;
            let vx = (mf * nf.vx + mt * nt.vx) / m;
            let vy = (mf * nf.vy + mt * nt.vy) / m;
            let ke0 =
                0.5 * (mf * (nf.vx * nf.vx + nf.vy * nf.vy) + mt * (nt.vx * nt.vx + nt.vy * nt.vy));
            lost += counted * (ke0 - 0.5 * m * (vx * vx + vy * vy));
            let y = (mf * nf.y + mt * nt.y) / m;
            let x = (mf * nf.x + mt * nt.x) / m;
            for n in [&mut *nf, &mut *nt] {
                n.vx = vx;
                n.vy = vy;
                n.x = x;
                n.y = y;
            }
            bonded[i] = true;
        }
    }
    lost
}
