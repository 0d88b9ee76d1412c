use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::route::router::{route, Target};
fn main() {
    let map = Map::load(
        std::path::Path::new("osm_samples/helsinki-center.osm.pbf"),
        &MapOptions::default(),
    )
    .unwrap();
    let args: Vec<String> = std::env::args().collect();
    let (lat, lon, to) = (
        args[1].parse().unwrap(),
        args[2].parse().unwrap(),
        args[3].clone(),
    );
    let r = route(
        &map,
        map.frame.to_enu(LatLon::new(lat, lon)),
        &Target::Name(to),
    )
    .unwrap();
    println!("length {:.1}", r.length_m());
    if let Some(a) = args.get(4) {
        let (a, b): (f64, f64) = {
            let v: Vec<f64> = a.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[1])
        };
        let mut s = a;
        while s <= b {
            println!(
                "  s {s:.0} {:?} bearing {:.0}",
                r.point_at(s),
                r.bearing_at(s)
            );
            s += 3.0;
        }
    }
    for (i, p) in r.passages.iter().enumerate() {
        println!(
            "passage {i} isect {} d {:.1} angle {:.0} turn {}",
            p.intersection, p.distance_m, p.angle_deg, p.is_turn
        );
    }
    for t in &r.turns {
        let i = &map.intersections[t.intersection];
        println!(
            "turn at {:.1} isect {} centre {:?} in {:?} out {} angle {:.0} {:?}",
            t.distance_m, t.intersection, i.centre_enu, t.in_arm, t.out_arm, t.angle_deg, t.class
        );
        for (k, a) in i.arms.iter().enumerate() {
            let off = {
                let d = a.dir_enu();
                let rel = a.mouth_enu - i.centre_enu;
                rel.x * d.y - rel.y * d.x
            };
            println!(
                "  arm {k} bearing {:.0} width {:.1} trim {:.1} offset {:.1} name {:?}",
                a.bearing_deg, a.width_m, a.trim_m, off, a.name
            );
        }
        for s in [-10.0, 0.0, 10.0, 20.0, 30.0] {
            let p = r.point_at(t.distance_m + s);
            println!(
                "  route at {s}: {:?} bearing {:.0}",
                p,
                r.bearing_at(t.distance_m + s)
            );
        }
    }
}
#[allow(dead_code)]
fn unused() {}
