//! The bevy_ecs integration: components, systems and the plugin. The only module that imports bevy_ecs.
