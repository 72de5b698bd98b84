//! The simulated tabletop: what is where. One world per run and name, shared by
//! the robot and the skill policy of that run (they are separate instances
//! built by separate constructors, as a lab's real robot and policy are); two
//! runs in one process never share one, whatever their worlds are called.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex, OnceLock};

pub const FRUITS: [&str; 3] = ["strawberry", "banana", "kiwi"];
pub const BOTTLES: [&str; 3] = ["tequila", "lime_juice", "orange_liqueur"];

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Fruit on the table, by kind.
    pub table: BTreeMap<String, u32>,
    /// Fruit in the blender jar, by kind.
    pub blender: BTreeMap<String, u32>,
    pub lid_closed: bool,
    pub blender_on: bool,
    /// Millilitres left in each bottle.
    pub bottles: BTreeMap<String, f64>,
    /// Millilitres of each ingredient in the shaker.
    pub shaker: BTreeMap<String, f64>,
    pub shaker_closed: bool,
    pub shakes: u32,
    pub glass_on_table: bool,
    pub glass_ml: f64,
    pub served: bool,
    /// What each gripper holds (left, right).
    pub held: [Option<String>; 2],
}

impl Scene {
    /// Both tasks' props: the smoothie's fruit and blender, the cocktail's bottles,
    /// shaker and glass. Counts can be changed per session.
    pub fn kitchen(fruit: &BTreeMap<String, u32>) -> Scene {
        let mut table: BTreeMap<String, u32> = [("strawberry", 4), ("banana", 3), ("kiwi", 2)]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        for (k, v) in fruit {
            table.insert(k.clone(), *v);
        }
        Scene {
            table,
            bottles: BOTTLES.iter().map(|b| (b.to_string(), 700.0)).collect(),
            glass_on_table: true,
            ..Scene::default()
        }
    }

    pub fn on_table(&self, fruit: &str) -> u32 {
        self.table.get(fruit).copied().unwrap_or(0)
    }

    pub fn in_blender(&self, fruit: &str) -> u32 {
        self.blender.get(fruit).copied().unwrap_or(0)
    }

    pub fn in_shaker(&self, bottle: &str) -> f64 {
        self.shaker.get(bottle).copied().unwrap_or(0.0)
    }
}

pub type SharedScene = Arc<Mutex<Scene>>;

fn registry() -> &'static Mutex<HashMap<String, SharedScene>> {
    static WORLDS: OnceLock<Mutex<HashMap<String, SharedScene>>> = OnceLock::new();
    WORLDS.get_or_init(Default::default)
}

fn key(run: &str, name: &str) -> String {
    format!("{run}\u{0}{name}")
}

/// A fresh world under `name` in `run` (a new robot instance starts a new episode).
pub fn create(run: &str, name: &str, scene: Scene) -> SharedScene {
    let shared = Arc::new(Mutex::new(scene));
    registry()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert(key(run, name), shared.clone());
    shared
}

/// The world a robot of `run` created under `name`, if any.
pub fn lookup(run: &str, name: &str) -> Option<SharedScene> {
    registry()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .get(&key(run, name))
        .cloned()
}

/// Forgets the world, when it is still `scene` (its robot is gone).
pub fn remove(run: &str, name: &str, scene: &SharedScene) {
    let mut worlds = registry().lock().unwrap_or_else(|e| e.into_inner());
    let k = key(run, name);
    if worlds.get(&k).is_some_and(|s| Arc::ptr_eq(s, scene)) {
        worlds.remove(&k);
    }
}

/// The scene kept in `path` (by [`keep`]).
pub fn read_kept(path: &std::path::Path) -> Result<Scene, String> {
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("world_file {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("world_file {}: {e}", path.display()))
}

/// Keeps `scene` in `path`, whole or not at all (written beside it, then renamed).
pub fn keep(path: &std::path::Path, scene: &Scene) -> Result<(), String> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".new");
    let text = serde_json::to_string(scene).map_err(|e| e.to_string())?;
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| format!("world_file {}: {e}", path.display()))
}

/// Locks a scene; a poisoned lock (a panic elsewhere) still yields the data.
pub fn lock(scene: &SharedScene) -> std::sync::MutexGuard<'_, Scene> {
    scene.lock().unwrap_or_else(|e| e.into_inner())
}
