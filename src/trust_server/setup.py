from setuptools import find_packages, setup

package_name = 'trust_server'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='mhmr developers',
    maintainer_email='mhmr@example.com',
    description='The mhmr trust server',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'trust_server_node = trust_server.node:main',
        ],
        # The seven models of SPEC section 6, found the way plugins are
        # (mhmr_common.plugins): one lookup path for all.
        'mhmr.trust_models': [
            'notrust = trust_server.models.notrust:NoTrust',
            'monir = trust_server.models.monir:Monir',
            'xu_dudek = trust_server.models.xu_dudek:XuDudek',
            'guo_yang = trust_server.models.guo_yang:GuoYang',
            'ali_et_al = trust_server.models.ali_et_al:AliEtAl',
            'guo_et_al = trust_server.models.guo_et_al:GuoEtAl',
            'ect = trust_server.models.ect:ECT',
        ],
    },
)
