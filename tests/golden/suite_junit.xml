<?xml version='1.0' encoding='utf-8'?>
<testsuites name="rig.paper" time="54.057" tests="40" failures="7" errors="0" skipped="0">
  <testsuite name="rig.paper" time="54.057" timestamp="2026-01-01T12:00:00" hostname="HOST" id="0" tests="40" failures="7" errors="0" skipped="0">
    <properties>
      <property name="rig.version" value="V" />
      <property name="python.version" value="V" />
      <property name="numpy.version" value="V" />
      <property name="numba.version" value="V" />
      <property name="python-can.version" value="V" />
      <property name="suite.source" value="profiles/paper/suite.yaml" />
      <property name="seed" value="1" />
      <property name="controllers" value="drc,arc,arnnc,arnnc_plus,baseline" />
      <property name="overrides" value="" />
      <property name="interrupted" value="False" />
      <property name="interrupted_by" value="" />
    </properties>
    <testcase classname="rig.paper.step" name="drc" time="20.654">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/step_drc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="7.9990000000000006" />
        <property name="metric.s1m_mm" value="2.08716200269278" />
        <property name="metric.s1r_pct" value="1.5902985931570843" />
        <property name="metric.s1rms_mm" value="1.4312687338413759" />
        <property name="metric.true_s1rms_mm" value="1.4319379765435718" />
      </properties>
      <system-out>record: TMP/step_drc</system-out>
    </testcase>
    <testcase classname="rig.paper.step" name="arc" time="20.808">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/step_arc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="7.9990000000000006" />
        <property name="metric.s1m_mm" value="3.1002369920684334" />
        <property name="metric.s1r_pct" value="1.1662205326013495" />
        <property name="metric.s1rms_mm" value="1.0495984793412145" />
        <property name="metric.true_s1rms_mm" value="1.0492486763417412" />
      </properties>
      <system-out>record: TMP/step_arc</system-out>
    </testcase>
    <testcase classname="rig.paper.step" name="arnnc" time="1.673">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/step_arnnc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="35.834" />
        <property name="metric.s1m_mm" value="1.2891675423042093" />
        <property name="metric.s1r_pct" value="0.35415126529111035" />
        <property name="metric.s1rms_mm" value="0.3187361387619993" />
        <property name="metric.true_s1rms_mm" value="0.31794915488342645" />
      </properties>
      <system-out>record: TMP/step_arnnc</system-out>
    </testcase>
    <testcase classname="rig.paper.step" name="arnnc_plus" time="1.591">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/step_arnnc_plus" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="7.9990000000000006" />
        <property name="metric.s1m_mm" value="0.592490057955114" />
        <property name="metric.s1r_pct" value="0.1591531946687801" />
        <property name="metric.s1rms_mm" value="0.1432378752019021" />
        <property name="metric.true_s1rms_mm" value="0.14184988747352006" />
      </properties>
      <system-out>record: TMP/step_arnnc_plus</system-out>
    </testcase>
    <testcase classname="rig.paper.step" name="baseline" time="2.396">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/step_baseline" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="7.9990000000000006" />
        <property name="metric.s1m_mm" value="1.5464275087247876" />
        <property name="metric.s1r_pct" value="0.3619678142024545" />
        <property name="metric.s1rms_mm" value="0.32577103278220904" />
        <property name="metric.true_s1rms_mm" value="0.32481653961097856" />
      </properties>
      <system-out>record: TMP/step_baseline</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="drc" time="1.307">
      <properties>
        <property name="outcome" value="FAIL" />
        <property name="record" value="TMP/sine_0125hz_drc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="7.9990000000000006" />
        <property name="metric.s1m_mm" value="4.791006472777817" />
        <property name="metric.s1r_pct" value="1.6178240376773203" />
        <property name="metric.s1rms_mm" value="1.4560416339095883" />
        <property name="metric.true_s1rms_mm" value="1.4564655776362991" />
      </properties>
      <failure message="s1rms_mm = 1.456, expected &lt;= 0.82; s1m_mm = 4.791, expected &lt;= 3.19">s1rms_mm = 1.456, expected &lt;= 0.82; s1m_mm = 4.791, expected &lt;= 3.19</failure>
      <system-out>record: TMP/sine_0125hz_drc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="arc" time="1.307">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_0125hz_arc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="7.9990000000000006" />
        <property name="metric.s1m_mm" value="2.625000000000002" />
        <property name="metric.s1r_pct" value="0.8606628736671671" />
        <property name="metric.s1rms_mm" value="0.7745965863004504" />
        <property name="metric.true_s1rms_mm" value="0.7742608463250201" />
      </properties>
      <system-out>record: TMP/sine_0125hz_arc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="arnnc" time="1.236">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_0125hz_arnnc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="11.959" />
        <property name="metric.s1m_mm" value="2.1330968111710895" />
        <property name="metric.s1r_pct" value="0.5503492124798398" />
        <property name="metric.s1rms_mm" value="0.49531429123185583" />
        <property name="metric.true_s1rms_mm" value="0.49561410838553777" />
      </properties>
      <system-out>record: TMP/sine_0125hz_arnnc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="arnnc_plus" time="1.363">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_0125hz_arnnc_plus" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="8.348" />
        <property name="metric.s1m_mm" value="0.582986981067804" />
        <property name="metric.s1r_pct" value="0.12285915777823847" />
        <property name="metric.s1rms_mm" value="0.11057324200041463" />
        <property name="metric.true_s1rms_mm" value="0.10825546917839682" />
      </properties>
      <system-out>record: TMP/sine_0125hz_arnnc_plus</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="baseline" time="1.026">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_0125hz_baseline" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="7.9990000000000006" />
        <property name="metric.s1m_mm" value="2.243315662336376" />
        <property name="metric.s1r_pct" value="0.5034428211770332" />
        <property name="metric.s1rms_mm" value="0.45309853905932984" />
        <property name="metric.true_s1rms_mm" value="0.45266425050599296" />
      </properties>
      <system-out>record: TMP/sine_0125hz_baseline</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="drc" time="1.438">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_025hz_drc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="2.5610525376530413" />
        <property name="metric.s1r_pct" value="1.0173150201694003" />
        <property name="metric.s1rms_mm" value="0.9155835181524602" />
        <property name="metric.true_s1rms_mm" value="0.9151042417586498" />
      </properties>
      <system-out>record: TMP/sine_025hz_drc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="arc" time="1.467">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_025hz_arc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="1.5881163355813965" />
        <property name="metric.s1r_pct" value="0.4757462159583767" />
        <property name="metric.s1rms_mm" value="0.42817159436253904" />
        <property name="metric.true_s1rms_mm" value="0.4273447146775704" />
      </properties>
      <system-out>record: TMP/sine_025hz_arc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="arnnc" time="1.338">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_025hz_arnnc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="31.985" />
        <property name="metric.s1m_mm" value="1.0445594353891279" />
        <property name="metric.s1r_pct" value="0.1940153032787154" />
        <property name="metric.s1rms_mm" value="0.17461377295084388" />
        <property name="metric.true_s1rms_mm" value="0.17319961928997468" />
      </properties>
      <system-out>record: TMP/sine_025hz_arnnc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="arnnc_plus" time="1.361">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_025hz_arnnc_plus" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="30.069" />
        <property name="metric.s1m_mm" value="0.5300476400105225" />
        <property name="metric.s1r_pct" value="0.09216728554164794" />
        <property name="metric.s1rms_mm" value="0.08295055698748315" />
        <property name="metric.true_s1rms_mm" value="0.07945531339512889" />
      </properties>
      <system-out>record: TMP/sine_025hz_arnnc_plus</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="baseline" time="1.343">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_025hz_baseline" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="1.9175095572521865" />
        <property name="metric.s1r_pct" value="0.5473305954894724" />
        <property name="metric.s1rms_mm" value="0.49259753594052513" />
        <property name="metric.true_s1rms_mm" value="0.4922088751184991" />
      </properties>
      <system-out>record: TMP/sine_025hz_baseline</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="drc" time="0.952">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_05hz_drc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="1.999" />
        <property name="metric.s1m_mm" value="1.9561395098077612" />
        <property name="metric.s1r_pct" value="1.1410171506232347" />
        <property name="metric.s1rms_mm" value="1.0269154355609111" />
        <property name="metric.true_s1rms_mm" value="1.0265161973676518" />
      </properties>
      <system-out>record: TMP/sine_05hz_drc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="arc" time="0.812">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_05hz_arc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="1.999" />
        <property name="metric.s1m_mm" value="0.9647158750390045" />
        <property name="metric.s1r_pct" value="0.4025575494652125" />
        <property name="metric.s1rms_mm" value="0.36230179451869127" />
        <property name="metric.true_s1rms_mm" value="0.36139082629186176" />
      </properties>
      <system-out>record: TMP/sine_05hz_arc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="arnnc" time="1.152">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_05hz_arnnc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="12.793000000000001" />
        <property name="metric.s1m_mm" value="0.8466763007559108" />
        <property name="metric.s1r_pct" value="0.26235773733842843" />
        <property name="metric.s1rms_mm" value="0.2361219636045856" />
        <property name="metric.true_s1rms_mm" value="0.2347094282875725" />
      </properties>
      <system-out>record: TMP/sine_05hz_arnnc</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="arnnc_plus" time="0.929">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_05hz_arnnc_plus" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="7.543" />
        <property name="metric.s1m_mm" value="0.5556989765447273" />
        <property name="metric.s1r_pct" value="0.1550548572311713" />
        <property name="metric.s1rms_mm" value="0.13954937150805416" />
        <property name="metric.true_s1rms_mm" value="0.13752446966350645" />
      </properties>
      <system-out>record: TMP/sine_05hz_arnnc_plus</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="baseline" time="0.848">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/sine_05hz_baseline" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="1.999" />
        <property name="metric.s1m_mm" value="2.079913533436284" />
        <property name="metric.s1r_pct" value="0.8719572494092992" />
        <property name="metric.s1rms_mm" value="0.7847615244683693" />
        <property name="metric.true_s1rms_mm" value="0.7841924761750814" />
      </properties>
      <system-out>record: TMP/sine_05hz_baseline</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="drc" time="1.659">
      <properties>
        <property name="outcome" value="FAIL" />
        <property name="record" value="TMP/load_5kg_drc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="14.221844081683393" />
        <property name="metric.s1r_pct" value="12.472568048936484" />
        <property name="metric.s1rms_mm" value="11.225311244042835" />
        <property name="metric.true_s1rms_mm" value="11.225325134928273" />
      </properties>
      <failure message="s1rms_mm = 11.23, expected &lt;= 1.88; s1m_mm = 14.22, expected &lt;= 4.77">s1rms_mm = 11.23, expected &lt;= 1.88; s1m_mm = 14.22, expected &lt;= 4.77</failure>
      <system-out>record: TMP/load_5kg_drc</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="arc" time="1.209">
      <properties>
        <property name="outcome" value="FAIL" />
        <property name="record" value="TMP/load_5kg_arc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="7.419323233817568" />
        <property name="metric.s1r_pct" value="6.29184443697631" />
        <property name="metric.s1rms_mm" value="5.6626599932786785" />
        <property name="metric.true_s1rms_mm" value="5.6623015028283525" />
      </properties>
      <failure message="s1rms_mm = 5.663, expected &lt;= 1.88; s1m_mm = 7.419, expected &lt;= 4.77">s1rms_mm = 5.663, expected &lt;= 1.88; s1m_mm = 7.419, expected &lt;= 4.77</failure>
      <system-out>record: TMP/load_5kg_arc</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="arnnc" time="1.175">
      <properties>
        <property name="outcome" value="FAIL" />
        <property name="record" value="TMP/load_5kg_arnnc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="6.619" />
        <property name="metric.s1m_mm" value="4.566006472777828" />
        <property name="metric.s1r_pct" value="2.7162030202504064" />
        <property name="metric.s1rms_mm" value="2.444582718225366" />
        <property name="metric.true_s1rms_mm" value="2.4444127294490405" />
      </properties>
      <failure message="s1rms_mm = 2.445, expected &lt;= 1.88">s1rms_mm = 2.445, expected &lt;= 1.88</failure>
      <system-out>record: TMP/load_5kg_arnnc</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="arnnc_plus" time="1.362">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/load_5kg_arnnc_plus" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="4.657" />
        <property name="metric.s1m_mm" value="0.4224055585444475" />
        <property name="metric.s1r_pct" value="0.08356569131306343" />
        <property name="metric.s1rms_mm" value="0.07520912218175708" />
        <property name="metric.true_s1rms_mm" value="0.07093490755936738" />
      </properties>
      <system-out>record: TMP/load_5kg_arnnc_plus</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="baseline" time="1.380">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/load_5kg_baseline" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="1.9631163355815913" />
        <property name="metric.s1r_pct" value="0.5416991848766789" />
        <property name="metric.s1rms_mm" value="0.487529266389011" />
        <property name="metric.true_s1rms_mm" value="0.4873980354206812" />
      </properties>
      <system-out>record: TMP/load_5kg_baseline</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="drc" time="1.149">
      <properties>
        <property name="outcome" value="FAIL" />
        <property name="record" value="TMP/load_8kg_drc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="21.07481403866955" />
        <property name="metric.s1r_pct" value="19.102605002432433" />
        <property name="metric.s1rms_mm" value="17.19234450218919" />
        <property name="metric.true_s1rms_mm" value="17.192880197523625" />
      </properties>
      <failure message="s1rms_mm = 17.19, expected &lt;= 2.31; s1m_mm = 21.07, expected &lt;= 5.41">s1rms_mm = 17.19, expected &lt;= 2.31; s1m_mm = 21.07, expected &lt;= 5.41</failure>
      <system-out>record: TMP/load_8kg_drc</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="arc" time="1.161">
      <properties>
        <property name="outcome" value="FAIL" />
        <property name="record" value="TMP/load_8kg_arc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="12.64317714479167" />
        <property name="metric.s1r_pct" value="11.34289976557254" />
        <property name="metric.s1rms_mm" value="10.208609789015286" />
        <property name="metric.true_s1rms_mm" value="10.209032198703605" />
      </properties>
      <failure message="s1rms_mm = 10.21, expected &lt;= 2.31; s1m_mm = 12.64, expected &lt;= 5.41">s1rms_mm = 10.21, expected &lt;= 2.31; s1m_mm = 12.64, expected &lt;= 5.41</failure>
      <system-out>record: TMP/load_8kg_arc</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="arnnc" time="1.353">
      <properties>
        <property name="outcome" value="FAIL" />
        <property name="record" value="TMP/load_8kg_arnnc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="3.999" />
        <property name="metric.s1m_mm" value="9.610510192662652" />
        <property name="metric.s1r_pct" value="7.6595596818206975" />
        <property name="metric.s1rms_mm" value="6.893603713638628" />
        <property name="metric.true_s1rms_mm" value="6.893790908194077" />
      </properties>
      <failure message="s1rms_mm = 6.894, expected &lt;= 2.31; s1m_mm = 9.611, expected &lt;= 5.41">s1rms_mm = 6.894, expected &lt;= 2.31; s1m_mm = 9.611, expected &lt;= 5.41</failure>
      <system-out>record: TMP/load_8kg_arnnc</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="arnnc_plus" time="1.449">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/load_8kg_arnnc_plus" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="28.075" />
        <property name="metric.s1m_mm" value="0.4556132616650721" />
        <property name="metric.s1r_pct" value="0.08394062919290349" />
        <property name="metric.s1rms_mm" value="0.07554656627361314" />
        <property name="metric.true_s1rms_mm" value="0.07136683151115401" />
      </properties>
      <system-out>record: TMP/load_8kg_arnnc_plus</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="baseline" time="1.307">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/load_8kg_baseline" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="4.128" />
        <property name="metric.s1m_mm" value="2.008038988436156" />
        <property name="metric.s1r_pct" value="0.5420060797444591" />
        <property name="metric.s1rms_mm" value="0.4878054717700132" />
        <property name="metric.true_s1rms_mm" value="0.4874385671652654" />
      </properties>
      <system-out>record: TMP/load_8kg_baseline</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="drc" time="1.348">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_step_drc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="28.049" />
        <property name="metric.s1m_mm" value="2.616006472777821" />
        <property name="metric.s1r_pct" value="1.0210320183308583" />
        <property name="metric.s1rms_mm" value="0.9189288164977725" />
        <property name="metric.true_s1rms_mm" value="0.91875005708344" />
      </properties>
      <system-out>record: TMP/disturbance_step_drc</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="arc" time="1.282">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_step_arc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="28.038" />
        <property name="metric.s1m_mm" value="1.5485682890750418" />
        <property name="metric.s1r_pct" value="0.47829388335536877" />
        <property name="metric.s1rms_mm" value="0.43046449501983186" />
        <property name="metric.true_s1rms_mm" value="0.43016766317359684" />
      </properties>
      <system-out>record: TMP/disturbance_step_arc</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="arnnc" time="1.336">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_step_arnnc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="32.034" />
        <property name="metric.s1m_mm" value="1.2806132616650645" />
        <property name="metric.s1r_pct" value="0.23308956612024054" />
        <property name="metric.s1rms_mm" value="0.20978060950821648" />
        <property name="metric.true_s1rms_mm" value="0.20832854953438054" />
      </properties>
      <system-out>record: TMP/disturbance_step_arnnc</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="arnnc_plus" time="1.440">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_step_arnnc_plus" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="28.954" />
        <property name="metric.s1m_mm" value="0.8474943996297363" />
        <property name="metric.s1r_pct" value="0.13019878976041538" />
        <property name="metric.s1rms_mm" value="0.11717891078437383" />
        <property name="metric.true_s1rms_mm" value="0.11490796557072405" />
      </properties>
      <system-out>record: TMP/disturbance_step_arnnc_plus</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="baseline" time="1.002">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_step_baseline" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="28.012" />
        <property name="metric.s1m_mm" value="1.9175095572521865" />
        <property name="metric.s1r_pct" value="0.5473272969892939" />
        <property name="metric.s1rms_mm" value="0.49259456729036455" />
        <property name="metric.true_s1rms_mm" value="0.49223468513677765" />
      </properties>
      <system-out>record: TMP/disturbance_step_baseline</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="drc" time="1.095">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_sine_drc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="27.703" />
        <property name="metric.s1m_mm" value="2.616006472777821" />
        <property name="metric.s1r_pct" value="1.0205270399509514" />
        <property name="metric.s1rms_mm" value="0.9184743359558564" />
        <property name="metric.true_s1rms_mm" value="0.9181217500974241" />
      </properties>
      <system-out>record: TMP/disturbance_sine_drc</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="arc" time="1.220">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_sine_arc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="28.299" />
        <property name="metric.s1m_mm" value="1.5881163355813965" />
        <property name="metric.s1r_pct" value="0.4713666370055718" />
        <property name="metric.s1rms_mm" value="0.4242299733050146" />
        <property name="metric.true_s1rms_mm" value="0.4236121214493904" />
      </properties>
      <system-out>record: TMP/disturbance_sine_arc</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="arnnc" time="1.304">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_sine_arnnc" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="30.005" />
        <property name="metric.s1m_mm" value="1.6482234770523325" />
        <property name="metric.s1r_pct" value="0.48292787708128937" />
        <property name="metric.s1rms_mm" value="0.4346350893731605" />
        <property name="metric.true_s1rms_mm" value="0.43387842926102616" />
      </properties>
      <system-out>record: TMP/disturbance_sine_arnnc</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="arnnc_plus" time="1.387">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_sine_arnnc_plus" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="30.269000000000002" />
        <property name="metric.s1m_mm" value="0.6537346480524342" />
        <property name="metric.s1r_pct" value="0.14233381323324074" />
        <property name="metric.s1rms_mm" value="0.12810043190991666" />
        <property name="metric.true_s1rms_mm" value="0.1258706012761281" />
      </properties>
      <system-out>record: TMP/disturbance_sine_arnnc_plus</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="baseline" time="1.075">
      <properties>
        <property name="outcome" value="PASS" />
        <property name="record" value="TMP/disturbance_sine_baseline" />
        <property name="seed" value="1" />
        <property name="metric.convergence_s" value="25.526" />
        <property name="metric.s1m_mm" value="1.9175095572521865" />
        <property name="metric.s1r_pct" value="0.5472892442055172" />
        <property name="metric.s1rms_mm" value="0.4925603197849654" />
        <property name="metric.true_s1rms_mm" value="0.4920231757297517" />
      </properties>
      <system-out>record: TMP/disturbance_sine_baseline</system-out>
    </testcase>
    <system-out />
    <system-err />
  </testsuite>
</testsuites>