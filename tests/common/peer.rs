//! A ROS 2 peer for the tests and benchmarks that talk to `mmcgan node` over DDS: one
//! ros2-client node with its own runtime and spinner. Included by path (benches are
//! separate crates), so it depends on nothing else in `tests/common`.

#![allow(dead_code)] // each user takes its own subset

use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile, Subscription,
};

pub struct Peer {
    pub node: Node,
    pub rt: tokio::runtime::Runtime,
}

impl Peer {
    /// A node named `name` on DDS domain `domain`, without rosout or parameter
    /// services (so it adds no topics of its own to what the node under test sees).
    pub fn new(domain: u16, name: &str) -> Self {
        let ctx = Context::with_options(ContextOptions::new().domain_id(domain)).unwrap();
        let mut node = ctx
            .new_node(
                NodeName::new("/", name).unwrap(),
                NodeOptions::new()
                    .enable_rosout(false)
                    .start_parameter_services(false),
            )
            .unwrap();
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.spawn(node.spinner().unwrap().spin());
        Self { node, rt }
    }

    pub fn publisher<T: serde::Serialize>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: QosProfile,
    ) -> Publisher<T> {
        let t = self.topic(topic, pkg, ty, &qos);
        self.node.create_publisher(&t, None).unwrap()
    }

    pub fn subscription<T: serde::de::DeserializeOwned + 'static>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: QosProfile,
    ) -> Subscription<T> {
        let t = self.topic(topic, pkg, ty, &qos);
        self.node.create_subscription(&t, Some(qos)).unwrap()
    }

    fn topic(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: &QosProfile,
    ) -> ros2_client::dds::rustdds::Topic {
        self.node
            .create_topic(
                &Name::parse(topic).unwrap(),
                MessageTypeName::new(pkg, ty),
                qos,
            )
            .unwrap()
    }
}
